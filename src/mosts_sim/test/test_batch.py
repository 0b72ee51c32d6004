"""The paper's mission in batch mode (Table 3 targets) and the CLI."""
import json
import math

import pytest

from mosts_sim import batch
from scvt_core.params import load_parameters


@pytest.fixture(scope='module')
def ideal():
    return batch.run_mission(None, load_parameters(), losses=False)


def test_paper_mission_ideal(ideal):
    r = ideal
    print(batch._format(r))
    assert 6500 <= r.motor_speed_min_rpm and r.motor_speed_max_rpm <= 7000
    assert abs(r.energy / 727.86 - 1) <= 0.25
    assert abs(r.diffdrive_energy / 1389.61 - 1) <= 0.25
    assert 0.45 <= r.ratio <= 0.60
    # the differential drive has a start-up current peak MOSTS does not
    assert r.diffdrive_start_current_peak > 5 * r.start_current_peak
    assert r.start_current_peak < 1.0
    # it went where the plan says (odometry, 20 m)
    assert r.distance == pytest.approx(20.0, abs=0.2)
    assert math.hypot(r.final_pose[0] - r.planned_pose[0], r.final_pose[1] - r.planned_pose[1]) < 0.6
    assert abs(r.energy_terms['residual']) < 0.005 * r.energy


def test_losses_raise_energy(ideal):
    params = load_parameters().replace(motor={'friction_torque': 0.02})
    r = batch.run_mission(None, params, losses=True)
    print(f'losses on: {r.energy:.1f} J (ideal {ideal.energy:.1f} J, measured 1294.92 J); '
          f'spin {r.energy_terms["spin"]:.1f} J, friction {r.energy_terms["friction"]:.1f} J')
    assert r.energy > ideal.energy
    assert r.energy_terms['spin'] > 0 and r.energy_terms['friction'] > 0
    assert abs(r.energy_terms['residual']) < 0.005 * r.energy


def test_cli_json_and_errors(capsys, tmp_path):
    short = tmp_path / 'short.yaml'
    short.write_text('name: short\nsegments:\n  - type: straight\n    distance: 1.0\n    time: 2.0\n')
    assert batch.main(['--mission', str(short), '--json']) == 0
    d = json.loads(capsys.readouterr().out)
    assert d['mission'] == 'short' and d['energy'] > 0 and d['distance'] == pytest.approx(1.0, abs=0.05)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: bad\nsegments:\n  - type: straight\n    distance: -1\n')
    assert batch.main(['--mission', str(bad)]) == 2
    assert 'batch_mission' in capsys.readouterr().err


def test_batch_reference_at_the_planner_rate_matches_every_step():
    """The batch mode re-plans the reference at the planner node's 250 Hz and moves it
    along its derivatives in between; the mission comes out as with a 1 kHz re-plan."""
    a, b = batch.run_mission(reference_rate=None), batch.run_mission(reference_rate=250.0)
    assert b.energy == pytest.approx(a.energy, rel=1e-3)
    assert math.hypot(b.final_pose[0] - a.final_pose[0], b.final_pose[1] - a.final_pose[1]) < 0.05
    assert b.max_tracking_error < 2e-3

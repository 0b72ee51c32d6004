"""The paper's mission in batch mode (Table 3 targets) and the CLI."""
import json
import math

from mosts_sim import batch
import pytest
from scvt_core.interfaces import REFERENCE_RATE
from scvt_core.params import load_parameters
from scvt_core.planning import Fault, MissionResult
from scvt_core.plant import PlantOptions
from scvt_core.sequencer import SequencerConfig


@pytest.fixture(scope='module')
def ideal():
    return batch.run_mission(None, load_parameters(), losses=False)


def test_paper_mission_ideal(ideal):
    """
    Check Table 3's simulation: MOSTS and the differential drive within 5 % of the paper.

    MOSTS 727.86 J and the differential drive 1389.61 J (ratio 0.524), each within 5 %, MOSTS
    counted back to its starting motor speed; the motor within 6500-7000 rpm; the pose closed
    within 1 % of the 20 m and 1 deg.
    """
    r = ideal
    print(batch.format_result(r))
    assert 6500 <= r.motor_speed_min_rpm and r.motor_speed_max_rpm <= 7000
    assert r.energy_counted_back == pytest.approx(727.86, rel=0.05)
    assert r.diffdrive_energy == pytest.approx(1389.61, rel=0.05)
    assert r.ratio == pytest.approx(0.524, abs=0.02)
    assert r.energy < r.energy_counted_back        # the flywheel gave energy to the mission
    # the differential drive has a start-up current peak MOSTS does not
    assert r.diffdrive_start_current_peak > 5 * r.start_current_peak
    assert r.start_current_peak < 1.0
    # it went where the plan says (odometry, 20 m)
    assert r.distance == pytest.approx(20.0, abs=0.2)
    assert r.pose_error < 0.01 * 20.0 and abs(math.degrees(r.final_pose[2])) < 1.0
    assert abs(r.energy_terms['residual']) < 0.005 * r.energy
    # through the runner and the sequencer: four switches, each after the wheels came to
    # rest (the law settles the variator at neutral after each run: a little late)
    assert r.result == MissionResult.SUCCEEDED and r.fault is None, r.message
    assert r.switch_attempts == 4
    assert 22.0 < r.duration < 26.0 and r.planned_duration == pytest.approx(22.0)


def test_losses_on_is_the_measured_run(ideal):
    """
    With the calibrated spin loss the mission draws what the paper measured on the robot.

    1294.92 J, within 10 % (raw and counted back), the spin loss most of the excess over the
    ideal run.
    """
    r = batch.run_mission(None, load_parameters(), losses=True)
    print(batch.format_result(r))
    assert r.result == MissionResult.SUCCEEDED, r.message
    assert r.energy == pytest.approx(1294.92, rel=0.10)
    assert r.energy_counted_back == pytest.approx(1294.92, rel=0.10)
    excess = r.energy_counted_back - ideal.energy_counted_back
    assert 0.8 * excess < r.energy_terms['spin'] < 1.2 * excess
    assert abs(r.energy_terms['residual']) < 0.005 * r.energy
    assert 6500 <= r.motor_speed_min_rpm and r.motor_speed_max_rpm <= 7000


def test_bearing_friction_is_a_term_of_its_own():
    params = load_parameters().replace(motor={'friction_torque': 0.02})
    r = batch.run_mission(None, params, losses=True)
    assert r.energy_terms['spin'] > 0 and r.energy_terms['friction'] > 0
    assert abs(r.energy_terms['residual']) < 0.005 * r.energy


def test_cli_json_and_errors(capsys, tmp_path):
    short = tmp_path / 'short.yaml'
    short.write_text('name: short\nsegments:\n'
                     '  - type: straight\n    distance: 1.0\n    time: 2.0\n')
    assert batch.main(['--mission', str(short), '--json']) == 0
    d = json.loads(capsys.readouterr().out)
    assert d['mission'] == 'short' and d['energy'] > 0
    assert d['distance'] == pytest.approx(1.0, abs=0.05)
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: bad\nsegments:\n  - type: straight\n    distance: -1\n')
    assert batch.main(['--mission', str(bad)]) == 2
    assert 'batch_mission' in capsys.readouterr().err


def test_batch_reference_at_the_planner_rate_matches_every_step():
    """
    Re-planning the reference at 100 Hz gives the mission of a re-plan at every plant step.

    The batch mode re-plans the reference at the planner node's rate (100 Hz) and moves it along
    its derivatives in between; the mission comes out as with a re-plan at every 1 ms plant step.
    """
    a, b = batch.run_mission(reference_rate=None), batch.run_mission()
    assert b.reference_rate == REFERENCE_RATE and a.reference_rate is None
    assert b.energy_counted_back == pytest.approx(a.energy_counted_back, rel=1e-3)
    assert math.hypot(b.final_pose[0] - a.final_pose[0], b.final_pose[1] - a.final_pose[1]) < 0.05
    assert b.max_tracking_error < a.max_tracking_error + 1e-3


def test_the_paper_force_model_closes_the_pose_too():
    """
    With the paper's F_i, F_o the mission is late but ends on the planned pose.

    The variator lags its reference (the vehicle's inertia a disturbance to the law): each run
    ends short and is closed in the switch period after it, so the mission is late but ends on
    the planned pose.
    """
    r = batch.run_mission(options=PlantOptions(force_model='paper'))
    print(batch.format_result(r))
    assert r.result == MissionResult.SUCCEEDED, r.message
    assert r.pose_error < 0.15 and abs(math.degrees(r.final_pose[2])) < 0.5
    assert r.duration > r.planned_duration + 1.0
    assert abs(r.energy_terms['residual']) < 0.005 * r.energy


@pytest.mark.parametrize('losses', [False, True])
def test_estimated_forces_close_the_mission_as_the_plants_do(ideal, losses):
    """
    The law on estimated forces (the hardware path) completes the mission as on the plant's own.

    The law on forces estimated from current and speeds (no force sensor) on the paper force
    model's saddle completes the mission as with the plant's own forces: the pose within 1 % of
    20 m and 1 deg, the energy within 2 %.
    """
    ref = ideal if not losses else batch.run_mission(losses=True)
    r = batch.run_mission(losses=losses, force_source='estimate')
    print(batch.format_result(r))
    assert r.result == MissionResult.SUCCEEDED, r.message
    assert r.pose_error < 0.01 * 20.0 and abs(math.degrees(r.final_pose[2])) < 1.0
    assert r.energy_counted_back == pytest.approx(ref.energy_counted_back, rel=0.02)
    assert r.max_tracking_error < math.radians(1.0)


def test_rates_and_command_delay():
    """
    The law at 1 kHz or with a 4 ms command delay runs the same mission; bad rates are refused.

    The same mission, a little more tracking error with the delay; rates that are not whole
    plant steps are refused.
    """
    base = batch.run_mission(control_rate=1000.0)
    late = batch.run_mission(control_rate=1000.0, command_delay=0.004)
    assert base.control_rate == 1000.0 and late.command_delay == 0.004
    for r in (base, late):
        assert r.result == MissionResult.SUCCEEDED and r.pose_error < 0.1, r.message
    assert late.max_tracking_error > base.max_tracking_error
    assert late.energy_counted_back == pytest.approx(base.energy_counted_back, rel=0.01)
    with pytest.raises(ValueError, match='control_rate 300 Hz'):
        batch.run_mission(control_rate=300.0)
    with pytest.raises(ValueError, match='command_delay'):
        batch.run_mission(command_delay=0.0015)
    with pytest.raises(ValueError, match='reference_rate'):
        batch.run_mission(reference_rate=-1.0)


def test_a_switch_fault_of_the_sequencer_fails_the_mission():
    """
    A switch fault of the sequencer fails the mission at once, with its detail.

    The sequencer's own bound on the swing (0.5 s, shorter than the 2 s swing) faults the first
    switch: the runner fails the mission with its detail, at once.
    """
    r = batch.run_mission(sequencer_config=SequencerConfig(switch_timeout=0.5))
    assert r.result == MissionResult.FAILED and r.fault == Fault.SWITCH_FAULT
    assert 'no end stop within 0.5 s' in r.message
    run_1 = 5.4333 + 0.05                     # run 1 and the switch settle time
    assert r.duration < run_1 + 0.5 + 0.2 and r.switch_attempts == 1

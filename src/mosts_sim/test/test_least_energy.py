"""
The paper mission with least-energy profiles in batch mode, losses on.

It completes within the sine plan's pose tolerances and uses no more energy than the sine
plan.
"""
import math
import os

from mosts_sim import batch
import pytest
from scvt_core.params import load_parameters
from scvt_core.planning import default_missions_dir, MissionResult, plan_mission, SplineProfile
from scvt_core.plant import PlantOptions

MISSIONS = default_missions_dir()
SINE = os.path.join(MISSIONS, 'paper.yaml')
LEAST = os.path.join(MISSIONS, 'paper_least_energy.yaml')
DISTANCE_TOLERANCE = 0.02        # of the mission's path length
YAW_TOLERANCE = math.radians(1.0)


@pytest.fixture(scope='module')
def runs():
    params = load_parameters()
    return {name: batch.run_mission(path, params, options=PlantOptions(losses=True))
            for name, path in (('sine', SINE), ('least', LEAST))}


def _yaw_error(r) -> float:
    d = r.final_pose[2] - r.planned_pose[2]
    return abs(math.atan2(math.sin(d), math.cos(d)))


def test_the_least_energy_plan_is_what_runs():
    plan = plan_mission(LEAST, load_parameters(), predict=False)
    assert sum(isinstance(s.profile, SplineProfile) for s in plan.segments) >= 3


@pytest.mark.parametrize('name', ['sine', 'least'])
def test_paper_mission_completes_within_the_pose_tolerances(runs, name):
    r = runs[name]
    assert r.result == MissionResult.SUCCEEDED, r.message
    length = plan_mission(SINE, load_parameters(), predict=False).total_distance
    assert r.pose_error <= DISTANCE_TOLERANCE * length, r.final_pose
    assert _yaw_error(r) <= YAW_TOLERANCE, r.final_pose
    assert r.slip_steps < 0.01 * r.steps


def test_least_energy_uses_no_more_energy_than_the_sine_with_losses(runs):
    s, le = runs['sine'], runs['least']
    print(f'batch, losses on: sine {s.energy:.2f} J in {s.duration:.2f} s, least-energy '
          f'{le.energy:.2f} J in {le.duration:.2f} s: saving {s.energy - le.energy:.2f} J '
          f'({100 * (1 - le.energy / s.energy):.2f} %), counted back '
          f'{s.energy_counted_back - le.energy_counted_back:.2f} J; stored '
          f'{s.energy_terms["stored"]:.1f} '
          f'/ {le.energy_terms["stored"]:.1f} J, copper {s.energy_terms["copper"]:.1f} / '
          f'{le.energy_terms["copper"]:.1f} J, spin {s.energy_terms["spin"]:.1f} / '
          f'{le.energy_terms["spin"]:.1f} J')
    assert le.energy <= s.energy
    for r in (s, le):
        assert abs(r.energy_terms['residual']) < 0.005 * r.energy

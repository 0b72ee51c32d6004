"""Fixtures of the cross-package process tests.

The batch reference of the paper's mission (mosts_sim.batch: the same cores as the graph
in one process, no ROS) is computed once per pytest process for every module that
compares a graph run with it; failures are counted so that a run's folder is kept when
a test using it failed.
"""
import functools

import pytest

import e2e_support
from e2e_support import PAPER_MISSION, plan_end


def pytest_runtest_logreport(report):
    if report.failed:
        e2e_support.FAILURES[0] += 1


@functools.lru_cache(maxsize=None)
def _batch_reference():
    from mosts_sim.batch import run_mission
    from scvt_core.planning import MissionResult
    r = run_mission(PAPER_MISSION)
    assert r.result == MissionResult.SUCCEEDED, f'the batch reference failed: {r.message}'
    print(f'\n[batch] {r.duration:.2f} s simulated in {r.wall_time:.1f} s: energy {r.energy:.1f} J '
          f'raw, {r.energy_counted_back:.1f} J counted back, differential drive '
          f'{r.diffdrive_energy:.1f} J')
    return r


@pytest.fixture(scope='module')
def batch_reference():
    """The paper mission in batch mode (ideal plant, as the graph's plant runs it)."""
    return _batch_reference()


@pytest.fixture(scope='module')
def paper_plan():
    """The paper mission's plan: end pose, path length, segment labels."""
    return plan_end(PAPER_MISSION)

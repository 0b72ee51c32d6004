"""Shared fixtures of the scvt_core tests: each plan is made once per pytest process."""
import functools
import os

import pytest

from scvt_core.params import load_parameters
from scvt_core.planning import default_missions_dir, load_mission, plan_mission


@functools.lru_cache(maxsize=None)
def _plan(path):
    return plan_mission(load_mission(path), load_parameters())


@pytest.fixture(scope='module')
def plan():
    """Return the paper mission's plan, with the offline prediction."""
    return _plan(os.path.join(default_missions_dir(), 'paper.yaml'))


@pytest.fixture(scope='module')
def rig_plan():
    """Return the runner tests' plan: data/rig_mission.yaml (own timings, not the paper's)."""
    return _plan(os.path.join(os.path.dirname(__file__), 'data', 'rig_mission.yaml'))

"""Shared fixtures of the scvt_core tests."""
import os

import pytest

from scvt_core.params import load_parameters
from scvt_core.planning import default_missions_dir, load_mission, plan_mission


@pytest.fixture(scope='session')
def plan():
    """The paper mission's plan, with the offline prediction."""
    return plan_mission(load_mission(os.path.join(default_missions_dir(), 'paper.yaml')),
                        load_parameters())


@pytest.fixture(scope='session')
def rig_plan():
    """The runner tests' plan: data/rig_mission.yaml (timings of its own, not the paper's)."""
    return plan_mission(load_mission(os.path.join(os.path.dirname(__file__), 'data',
                                                  'rig_mission.yaml')), load_parameters())

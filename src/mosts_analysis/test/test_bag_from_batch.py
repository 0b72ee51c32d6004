"""
Bags from the batch mode (mosts_analysis.bag_from_batch).

The recorded topics at the contract's rates, the batch's own run in them, and its energy in
the account.
"""
import json
import math

from mosts_analysis.bag.decode import BagDecoder
from mosts_analysis.bag.storage import open_bag
from mosts_analysis.bag_from_batch import bag_from_batch
from mosts_analysis.energy_report import report
import numpy as np
import pytest
from scvt_core import interfaces
from scvt_core.params import from_flat, load_parameters
from scvt_core.plant import PlantOptions

MISSION = """name: short
segments:
  - type: straight
    label: run
    distance: 2.0
    time: 2.5
  - type: pivot
    label: turn
    angle_deg: 90
    direction: ccw
    time: 1.0
    switch_time: 0.6
"""


@pytest.fixture(scope='module')
def made(tmp_path_factory):
    path = tmp_path_factory.mktemp('sim') / 'bag'
    params = load_parameters()
    rec = bag_from_batch(path, MISSION, params, PlantOptions(losses=True))
    return path, rec, params


def _rate(bag, topic):
    dec = BagDecoder(bag)
    a = dec.decode(topic, ['header.stamp.sec', 'header.stamp.nanosec'])
    t = a.stamp_ns() * 1e-9
    return 1.0 / float(np.median(np.diff(t))), t


def test_topics_at_the_contract_rates(made):
    path, rec, _params = made
    bag = open_bag(path)
    for name in ('/motor/state', '/scvt/state', '/joint_states', '/odom',
                 '/pivot_switch/state', '/mission/state'):
        assert name in bag.topics, name
    fast, t = _rate(bag, '/motor/state')
    assert fast == pytest.approx(interfaces.CONTROL_RATE, rel=1e-4)
    assert t[-1] - t[0] == pytest.approx(rec.result.duration, abs=1.5 / fast)
    slow, _ = _rate(bag, '/joint_states')
    assert slow == pytest.approx(interfaces.SLOW_RATE, rel=1e-4)
    # the run's parameters travel in the metadata
    meta = json.loads(bag.metadata['custom_data']['mosts.params'])
    assert from_flat(meta) == rec.params


def test_the_bag_holds_the_batch_run(made):
    path, rec, params = made
    acc, run, _bag = report(path, params, baseline=False)
    assert rec.result.result is not None and rec.result.result.value == 'succeeded'
    # one mission window, from the goal to DONE, over the whole run
    assert len(acc['missions']) == 1 and acc['missions'][0]['end'] == 'done'
    # the account of the 250 Hz samples against the batch's 1 kHz integral
    assert acc['mission_energy'] == pytest.approx(rec.result.energy, rel=5e-3)
    # the samples are the plant's: wheel speeds follow the ratio, the pivot counter-rotates
    k = params.scvt.input_contact_radius / params.scvt.output_contact_radius
    expect = k * np.tan(rec.fast['variator_angle']) * rec.fast['input_speed']
    stick = ~rec.fast['slip'] & (rec.fast['pivot_mode'] != 2)
    assert np.allclose(rec.fast['right_output_speed'][stick], expect[stick], atol=1e-6)
    assert np.any(rec.fast['left_output_speed'] * rec.fast['right_output_speed'] < -1e-3)
    assert math.isclose(run.motor_t[-1], rec.result.duration, abs_tol=0.005)

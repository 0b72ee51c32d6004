import math

import numpy as np
import pytest

from scvt_core.diffdrive import DiffDriveBaseline
from scvt_core.params import load_parameters


@pytest.fixture(scope='module')
def params():
    return load_parameters()


def test_constant_speed_energy_matches_hand_calculation(params):
    t = np.linspace(0.0, 5.0, 5001)
    w = np.full_like(t, 20.0)             # wheels at 20 rad/s (1.6 m/s)
    r = DiffDriveBaseline(params).simulate(t, w, w)
    mp = params.motor
    tm = 0.5 * params.vehicle.load_torque / 6.0 * math.tanh(20.0 / 0.05)
    i = tm / mp.torque_constant
    e = mp.armature_resistance * i + mp.back_emf_constant * 120.0
    assert r.current[0, 100] == pytest.approx(i)
    assert r.energy == pytest.approx(2 * e * i * 5.0, rel=1e-6)
    assert r.saturated == 0


def test_start_up_current_peak_and_inertia(params):
    t = np.linspace(0.0, 2.0, 2001)
    w = 15.0 * 0.5 * (1 - np.cos(np.pi * np.clip(t, 0, 1)))   # sine ramp to 15 rad/s
    base = DiffDriveBaseline(params, vehicle_inertia=False).simulate(t, w, w)
    full = DiffDriveBaseline(params).simulate(t, w, w)
    # the load torque appears as soon as the wheels move: ~13 A within 0.1 s
    assert base.current[0, 100] > 12.0
    assert full.energy > base.energy and full.peak_current > base.peak_current
    # a pivot: wheels opposite, currents opposite
    piv = DiffDriveBaseline(params).simulate(t, -w, w)
    assert np.allclose(piv.current[0], -piv.current[1])


def test_bad_input(params):
    dd = DiffDriveBaseline(params)
    t = np.linspace(0, 1, 10)
    with pytest.raises(ValueError):
        dd.simulate(t, np.zeros(9), np.zeros(10))
    w = np.zeros(10)
    w[3] = np.nan
    with pytest.raises(ValueError):
        dd.simulate(t, w, np.zeros(10))
    with pytest.raises(ValueError):
        dd.simulate(t[::-1], np.zeros(10), np.zeros(10))
    with pytest.raises(ValueError):
        DiffDriveBaseline(params, gear_ratio=0.0)

"""
Regression reference of the plant.

Every PlantState and Sensors record (and the energy balance) of a set of scenarios is
bit-identical to the stored reference (data/plant_reference.json.gz).

The scenarios cover HOLD, the shift and pivot watchdogs, slip and re-stick, the angle
and rate limits, pivot swings (with and without the traction limit), losses, road
grade, the 'paper' force model, the 'axis' spin form, the rolling load, set_voltage,
set_state and reset overrides, seeded sensor noise, a 0.5 ms step and explicit step
lengths. The commands come from the closed-form schedule below (no controller module),
and the physical parameters from the reference file, so the records depend only on the
plant and the equations it imports (scvt_core.model, vehicle, spin_loss, motor).

The reference holds, per scenario, a SHA-256 of each block of ``BLOCK`` records (the
repr of every field: exact for floats) and the full records at the block boundaries;
a mismatch names the scenario, the first differing block and, at a boundary, the
field. Floats come from the platform's libm (math.tan, exp, ...): the reference is that
of CPython on x86-64 Linux (glibc).

An intended change of the plant's behaviour (or of the equations it imports) changes
the records; regenerate the reference then (it takes the parameters of config/mosts.yaml
at that time), and say why in the commit:

    source tools/env.sh && python src/scvt_core/test/test_plant_regression.py --regenerate
"""
from __future__ import annotations

import dataclasses
import gzip
import hashlib
import json
import math
import os
import sys

import pytest

from scvt_core.params import flatten, from_flat, load_parameters
from scvt_core.plant import (DIRECTION_OFF, DIRECTION_TO_DRIVE, DIRECTION_TO_PIVOT, MODE_FORCE,
                             MODE_HOLD, PIVOT_MOVING, PIVOT_PIVOT, Plant, PlantOptions)

REFERENCE = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'data',
                         'plant_reference.json.gz')
BLOCK = 250          # records per hash block (and between two stored full records)
FORMAT = 1


# ---------------------------------------------------------------------- command schedule
def pd_force(plant, theta_d, kp=40.0, kd=3.0):
    """Return a PD shifting force on the true state (the plant saturates it)."""
    s = plant.state
    return kp * (theta_d - s.variator_angle) - kd * s.variator_velocity


def drive(plant, rec, steps, theta_d=None, force=None, pivot=None, dt=None):
    """
    Step the plant ``steps`` times, sending commands and recording each step.

    Each step sends a shift command (PD towards ``theta_d``, the constant ``force``, or HOLD
    when both are None; none at all when ``force`` is False), the pivot command ``pivot``
    (none when None), steps and records.
    """
    for _ in range(steps):
        if force is False:
            pass
        elif theta_d is not None:
            plant.set_shift_command(MODE_FORCE, pd_force(plant, theta_d))
        elif force is not None:
            plant.set_shift_command(MODE_FORCE, force)
        else:
            plant.set_shift_command(MODE_HOLD)
        if pivot is not None:
            plant.set_pivot_command(pivot)
        plant.step(dt)
        rec(plant)


def _hold(p, rec):
    plant = Plant(p, PlantOptions(force_model='contact'))
    plant.reset(variator_angle=0.1)
    rec(plant)
    drive(plant, rec, 400)


def _watchdog(p, rec):
    plant = Plant(p, PlantOptions(force_model='contact'))
    plant.reset(variator_angle=0.05)
    rec(plant)
    plant.set_shift_command(MODE_FORCE, 0.5)
    drive(plant, rec, 500, force=False)            # silence: HOLD after command_timeout
    drive(plant, rec, 150, force=-0.3)
    plant.set_shift_command(MODE_FORCE, 2)         # an int force (the checked path)
    drive(plant, rec, 50, force=False)
    with pytest.raises(ValueError):
        plant.set_shift_command(MODE_FORCE, math.nan)   # HOLD applied
    drive(plant, rec, 50, force=False)
    drive(plant, rec, 50, force=1e6)               # saturated
    with pytest.raises(ValueError):
        plant.set_shift_command(9, 0.0)
    drive(plant, rec, 50, force=False)
    # pivot watchdog: one command, then silence
    plant.set_pivot_command(DIRECTION_TO_PIVOT)
    drive(plant, rec, 400)
    with pytest.raises(ValueError):
        plant.set_pivot_command(3)
    drive(plant, rec, 50)


def _slip(p, rec):
    plant = Plant(p, PlantOptions(force_model='contact'))
    plant.reset(variator_angle=0.0)
    rec(plant)
    drive(plant, rec, 400, theta_d=math.radians(20))   # a fast shift slips the output
    drive(plant, rec, 400, theta_d=math.radians(-10))
    drive(plant, rec, 400, theta_d=math.radians(3))


def _angle_limits(p, rec):
    plant = Plant(p, PlantOptions(force_model='contact'))
    plant.reset(variator_angle=0.8)
    rec(plant)
    drive(plant, rec, 300, force=5.0)
    drive(plant, rec, 700, force=-5.0)
    drive(plant, rec, 300, theta_d=0.0)


def _pivot(p, rec, traction_limit):
    plant = Plant(p, PlantOptions(force_model='contact', traction_limit=traction_limit))
    plant.reset(variator_angle=0.04)
    rec(plant)
    drive(plant, rec, 300, theta_d=0.04)
    drive(plant, rec, 2300, theta_d=0.02, pivot=DIRECTION_TO_PIVOT)     # swing, end stop
    drive(plant, rec, 300, theta_d=0.03, pivot=DIRECTION_OFF)          # turn in place
    drive(plant, rec, 600, theta_d=0.0, pivot=DIRECTION_TO_DRIVE)      # part of the way
    drive(plant, rec, 300, theta_d=0.0, pivot=DIRECTION_TO_PIVOT)      # reverse mid-swing
    drive(plant, rec, 2300, theta_d=0.05, pivot=DIRECTION_TO_DRIVE)    # back to drive


def _pivot_slip(p, rec):
    _pivot(p, rec, True)


def _pivot_stick(p, rec):
    _pivot(p, rec, False)


def _losses(p, rec):
    plant = Plant(p, PlantOptions(force_model='contact', losses=True))
    plant.reset(variator_angle=0.02)
    rec(plant)
    drive(plant, rec, 600, theta_d=math.radians(6))
    drive(plant, rec, 600, theta_d=math.radians(-3))
    drive(plant, rec, 300)


def _grade(p, rec):
    climb = p.replace(vehicle={'road_grade': math.radians(10)})
    plant = Plant(climb, PlantOptions(force_model='contact'))
    rec(plant)
    drive(plant, rec, 800, theta_d=math.radians(5))
    drive(plant, rec, 400, theta_d=math.radians(1))
    drive(plant, rec, 2200, theta_d=0.0, pivot=DIRECTION_TO_PIVOT)
    drive(plant, rec, 300, theta_d=math.radians(1))


def _paper_forces(p, rec):
    plant = Plant(p, PlantOptions(force_model='paper'))
    plant.reset(variator_angle=math.radians(8))
    rec(plant)
    drive(plant, rec, 300, theta_d=math.radians(8))
    plant.state.variator_angle += 1e-3             # the saddle of eq. 14 runs away
    drive(plant, rec, 300, force=0.0)
    drive(plant, rec, 400, theta_d=math.radians(4))


def _spin_axis(p, rec):
    friction = p.replace(motor={'friction_torque': 0.01})
    plant = Plant(friction, PlantOptions(force_model='contact', losses=True, spin_form='axis'))
    plant.reset(variator_angle=-0.05)
    rec(plant)
    drive(plant, rec, 500, theta_d=0.1)
    drive(plant, rec, 500, theta_d=-0.1)


def _rolling(p, rec):
    friction = p.replace(motor={'friction_torque': 0.02})
    plant = Plant(friction, PlantOptions(force_model='contact', load_model='rolling',
                                         losses=True, spin_loss=False))
    plant.reset(variator_angle=0.03)
    rec(plant)
    drive(plant, rec, 600, theta_d=0.08)
    drive(plant, rec, 400, theta_d=-0.02)


def _voltage_state(p, rec):
    plant = Plant(p, PlantOptions(force_model='contact'))
    rec(plant)
    drive(plant, rec, 300, theta_d=0.05)
    plant.set_voltage(9.0)
    drive(plant, rec, 300, theta_d=0.05)
    plant.set_voltage(-6)
    drive(plant, rec, 300, theta_d=0.02)
    plant.set_state(0.07, 0.5, 400.0, 1.5, -0.5, 4.0)
    rec(plant)
    drive(plant, rec, 300, theta_d=0.07)
    with pytest.raises(ValueError):
        plant.set_voltage(math.inf)
    plant.reset(variator_angle=0.02, motor_speed=300.0, x=1.0, y=2.0, yaw=-1.0,
                pivot_mode=PIVOT_PIVOT)
    rec(plant)
    drive(plant, rec, 300, theta_d=0.04)
    plant.advance(0.05)
    rec(plant)


def _half_ms(p, rec):
    plant = Plant(p, PlantOptions(force_model='contact', step=5e-4, losses=True))
    plant.reset(variator_angle=0.01)
    rec(plant)
    drive(plant, rec, 1200, theta_d=0.06)
    drive(plant, rec, 1500, theta_d=0.0, pivot=DIRECTION_TO_PIVOT)
    drive(plant, rec, 300, theta_d=0.02, pivot=DIRECTION_TO_PIVOT, dt=2e-3)   # explicit dt
    drive(plant, rec, 300, theta_d=0.0, pivot=DIRECTION_TO_DRIVE, dt=1e-3)


def _noise(p, rec):
    plant = Plant(p, PlantOptions(force_model='contact', current_noise=0.1, voltage_noise=0.05,
                                  angle_noise=1e-3, pivot_current_noise=0.02, seed=7))
    rec(plant)
    drive(plant, rec, 400, theta_d=0.03, pivot=DIRECTION_TO_PIVOT)


def _initial_options(p, rec):
    plant = Plant(p, PlantOptions(force_model='contact', initial_variator_angle=0.1,
                                  initial_motor_speed=500.0,
                                  initial_pivot_mode=PIVOT_PIVOT, voltage=10.0,
                                  traction_limit=False, command_timeout=0.05,
                                  pivot_command_timeout=0.1, pivot_current_tau=0.01,
                                  end_stop_hold=0.05, input_encoder_cpr=4096,
                                  output_encoder_cpr=512, variator_angle_bits=10))
    rec(plant)
    drive(plant, rec, 300, theta_d=0.3)
    drive(plant, rec, 2300, theta_d=0.0, pivot=DIRECTION_TO_DRIVE)


SCENARIOS = {
    'hold': _hold, 'watchdog': _watchdog, 'slip': _slip, 'angle_limits': _angle_limits,
    'pivot_slip': _pivot_slip, 'pivot_stick': _pivot_stick, 'losses': _losses,
    'grade': _grade, 'paper_forces': _paper_forces, 'spin_axis': _spin_axis,
    'rolling': _rolling, 'voltage_state': _voltage_state, 'half_ms': _half_ms,
    'noise': _noise, 'initial_options': _initial_options,
}


# ---------------------------------------------------------------------- records
def _fields(cls):
    return [f.name for f in dataclasses.fields(cls)]


class Recorder:
    """
    Collects one record per call and hashes the records in blocks of BLOCK records.

    A record holds the PlantState and Sensors fields named by the reference, plus the energy
    balance. Also notes which cases the records show (``seen``: the test checks each scenario
    still reaches the cases it is there for).
    """

    def __init__(self, state_fields, sensor_fields):
        self.state_fields, self.sensor_fields = state_fields, sensor_fields
        self.blocks, self.boundaries = [], []
        self.n = 0
        self._h = hashlib.sha256()
        self.last = None
        self.seen = set()
        self._slipped = False

    def _note(self, s, rate_max):
        if self._slipped and not s.slip:
            self.seen.add('restick')
        self._slipped = s.slip
        self.seen.update(k for k, on in (
            ('hold', s.shift_mode == MODE_HOLD), ('force', s.shift_mode == MODE_FORCE),
            ('watchdog', s.watchdog), ('slip', s.slip), ('angle_limit', s.at_angle_limit),
            ('moving', s.pivot_mode == PIVOT_MOVING), ('pivot', s.pivot_mode == PIVOT_PIVOT),
            ('end_stop', s.end_stop), ('impact', s.impact_loss > 0.0),
            ('spin_loss', s.spin_loss > 0.0), ('friction_loss', s.friction_loss > 0.0),
            ('potential', s.potential_energy != 0.0),
            ('rate_limit', abs(s.variator_velocity) == rate_max)) if on)

    def __call__(self, plant):
        s, m = plant.state, plant.sensors()
        self._note(s, plant.params.scvt.variator_rate_max)
        bal = plant.energy_balance()
        r = ([getattr(s, f) for f in self.state_fields]
             + [getattr(m, f) for f in self.sensor_fields]
             + [bal[k] for k in sorted(bal)])
        self._h.update(repr(r).encode())
        if self.n % BLOCK == 0:
            self.boundaries.append(r)
        self.n += 1
        self.last = r
        if self.n % BLOCK == 0:
            self._close()

    def _close(self):
        self.blocks.append(self._h.hexdigest())
        self._h = hashlib.sha256()

    def finish(self) -> dict:
        if self.n % BLOCK:
            self._close()
        return {'records': self.n, 'blocks': self.blocks, 'boundaries': self.boundaries,
                'last': self.last, 'seen': sorted(self.seen)}


def run_scenario(name, params, state_fields, sensor_fields) -> dict:
    rec = Recorder(state_fields, sensor_fields)
    SCENARIOS[name](params, rec)
    return rec.finish()


# what each scenario must exercise to be worth its records
EXPECTED = {
    'hold': {'hold'}, 'watchdog': {'force', 'watchdog', 'hold'},
    'slip': {'slip', 'restick', 'impact'},
    'angle_limits': {'angle_limit', 'rate_limit', 'slip'},
    'pivot_slip': {'moving', 'pivot', 'end_stop', 'slip', 'restick'},
    'pivot_stick': {'moving', 'pivot', 'end_stop', 'impact'}, 'losses': {'spin_loss'},
    'grade': {'potential', 'pivot'}, 'paper_forces': {'force', 'angle_limit'},
    'spin_axis': {'spin_loss', 'friction_loss'}, 'rolling': {'friction_loss'},
    'voltage_state': {'pivot'}, 'half_ms': {'moving', 'spin_loss'}, 'noise': {'moving'},
    'initial_options': {'pivot', 'moving', 'end_stop'},
}


def generate(params=None) -> dict:
    """Return the reference document of the current plant."""
    params = params or load_parameters()
    sf, mf = _fields(type(Plant(params).state)), _fields(type(Plant(params).sensors()))
    return {'format': FORMAT, 'block': BLOCK, 'params': flatten(params),
            'state_fields': sf, 'sensor_fields': mf,
            'scenarios': {n: run_scenario(n, params, sf, mf) for n in SCENARIOS}}


def write_reference(path=REFERENCE) -> None:
    doc = generate()
    for sc in doc['scenarios'].values():
        del sc['seen']                  # checked against EXPECTED, not stored
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with gzip.GzipFile(path, 'wb', mtime=0) as fh:
        fh.write(json.dumps(doc, separators=(',', ':')).encode())


def load_reference(path=REFERENCE) -> dict:
    with gzip.open(path, 'rb') as fh:
        return json.loads(fh.read().decode())


# ---------------------------------------------------------------------- tests
@pytest.fixture(scope='module')
def reference():
    ref = load_reference()
    assert ref['format'] == FORMAT and ref['block'] == BLOCK
    return ref


@pytest.fixture(scope='module')
def ref_params(reference):
    return from_flat(reference['params'], base=load_parameters())


@pytest.fixture(scope='module')
def runs(reference, ref_params):
    """Each scenario's records now, run once for the tests that need them."""
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = run_scenario(name, ref_params, reference['state_fields'],
                                       reference['sensor_fields'])
        return cache[name]
    return get


def _same(a, b) -> bool:
    """Bit-identical (NaN equals NaN; -0.0 differs from 0.0)."""
    return repr(a) == repr(b)


@pytest.mark.parametrize('name', sorted(SCENARIOS))
def test_records_match_reference(name, reference, ref_params, runs):
    assert name in reference['scenarios'], f'{name}: no reference (regenerate)'
    want = reference['scenarios'][name]
    names = (reference['state_fields'] + ['sensors.' + f for f in reference['sensor_fields']]
             + ['energy_balance.' + k for k in sorted(Plant(ref_params).energy_balance())])
    got = runs(name)
    assert got['records'] == want['records'], f'{name}: record count'
    for b, (rg, rw) in enumerate(zip(got['boundaries'], want['boundaries'])):
        diff = [(k, w, g) for k, w, g in zip(names, rw, rg) if not _same(w, g)]
        assert not diff, f'{name}: record {b * BLOCK} differs (field, reference, now): {diff[:8]}'
    for b, (hg, hw) in enumerate(zip(got['blocks'], want['blocks'])):
        assert hg == hw, f'{name}: records {b * BLOCK}..{(b + 1) * BLOCK - 1} differ'
    diff = [(k, w, g) for k, w, g in zip(names, want['last'], got['last']) if not _same(w, g)]
    assert not diff, f'{name}: last record differs: {diff[:8]}'


@pytest.mark.parametrize('name', sorted(SCENARIOS))
def test_scenario_exercises_its_case(name, runs):
    missing = EXPECTED[name] - set(runs(name)['seen'])
    assert not missing, f'{name} no longer reaches {sorted(missing)}'


def test_reference_detects_a_change(reference, ref_params):
    """A plant that differs in the last bit of one option gives other records."""
    rec = Recorder(reference['state_fields'], reference['sensor_fields'])
    volts = math.nextafter(ref_params.motor.rated_voltage, math.inf)
    plant = Plant(ref_params, PlantOptions(force_model='contact', voltage=volts))
    plant.reset(variator_angle=0.1)
    rec(plant)
    drive(plant, rec, 400)
    got = rec.finish()
    assert got['records'] == reference['scenarios']['hold']['records']
    assert got['blocks'][0] != reference['scenarios']['hold']['blocks'][0]


if __name__ == '__main__':
    if sys.argv[1:] == ['--regenerate']:
        write_reference()
        print(f'wrote {REFERENCE}')
    else:
        print(__doc__)
        sys.exit(2)

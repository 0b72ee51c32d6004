import dataclasses
import json
import math

import numpy as np
import pytest

from scvt_core import spin_loss as sl
from scvt_core.params import load_parameters

RPM3000 = 3000 * 2 * math.pi / 60


@pytest.fixture(scope='module')
def p():
    return load_parameters().scvt


def test_hertz_radius(p):
    c = sl.hertz_radius(p.normal_force, p.sphere_radius, p.youngs_modulus)
    print(f'Hertz contact radius {c * 1e3:.3f} mm (paper 0.59 mm)')
    assert 0.55e-3 <= c <= 0.62e-3
    assert (sl.hertz_approach(p.normal_force, p.sphere_radius, p.youngs_modulus)
            < 1e-3 * p.sphere_radius)


@pytest.mark.parametrize('form', sl.FORMS)
@pytest.mark.parametrize('w', [0.0, 1.0, 10.0, 40.0, 314.0, 2000.0])
def test_closed_form_matches_integral(p, form, w):
    cf = sl.spin_moment(w, p, form)
    num = sl.spin_moment_numeric(w, p, form)
    assert cf == pytest.approx(num, rel=2e-4)


def test_constant_mu_limit(p):
    for mu in (0.05, 0.1):
        q = dataclasses.replace(p, mu_static=mu, spin_mu_static=mu, mu_kinetic=mu)
        c = sl.hertz_radius(q.normal_force, q.sphere_radius, q.youngs_modulus)
        for w in (1.0, 500.0):
            assert sl.spin_moment(w, q) == pytest.approx(
                3 * math.pi / 16 * mu * q.normal_force * c, rel=1e-12)
            assert sl.spin_moment_numeric(w, q) == pytest.approx(
                3 * math.pi / 16 * mu * q.normal_force * c, rel=1e-8)
            assert sl.spin_moment(w, q, 'axis') == pytest.approx(
                0.75 * mu * q.normal_force * c, rel=1e-12)


def test_moment_falls_with_speed(p):
    m = [sl.spin_moment(w, p) for w in (0.0, 5.0, 20.0, 100.0, 1000.0, 1e5)]
    assert all(a > b for a, b in zip(m, m[1:]))
    assert m[0] == pytest.approx(sl.spin_moment_constant_mu(p.spin_mu_static, p))
    assert m[-1] == pytest.approx(sl.spin_moment_constant_mu(p.mu_kinetic, p), rel=1e-3)


def test_fig8_shape(p):
    th = np.radians(np.linspace(0, 60, 31))
    res = sl.sweep(p, RPM3000, th)
    rows = res['rows']
    inp = [r['input_disc'] for r in rows]
    assert max(inp) == pytest.approx(min(inp))                 # input discs: constant
    for k in ('output_disc', 'variator', 'total'):
        v = [r[k] for r in rows]
        assert all(a >= b - 1e-15 for a, b in zip(v, v[1:])), k  # fall as theta rises
        assert v[0] > v[-1]


def test_fig8_total_magnitude(p):
    """Paper: total over the six contacts 'almost 0.076 Nm', mean 0.072 Nm at 3000 rpm."""
    res = sl.sweep(p, RPM3000, np.radians(np.linspace(0, 60, 61)))
    print(f"total spin moment at 3000 rpm: max {res['total_max']:.4f}, "
          f"mean {res['total_mean']:.4f} Nm "
          f'with mu_k = {p.mu_kinetic}')
    assert 0.05 <= res['total_mean'] <= 0.10


def test_input_loss_torque(p):
    assert sl.input_loss_torque(0.1, 0.0, p) == 0.0
    t = sl.input_loss_torque(0.1, 700.0, p)
    assert t > 0 and sl.input_loss_torque(0.1, -700.0, p) == pytest.approx(-t)
    assert t * 700.0 == pytest.approx(sl.spin_power(0.1, 700.0, p))


def test_cli(capsys):
    """The table and the JSON (the figure is mosts_analysis' plot_spin_loss)."""
    assert sl.main(['--points', '7']) == 0
    assert 'total max' in capsys.readouterr().out
    assert sl.main(['--json', '--points', '3', '--form', 'axis']) == 0
    d = json.loads(capsys.readouterr().out)
    assert d['form'] == 'axis' and len(d['rows']) == 3
    assert sl.main(['--points', '1']) == 2

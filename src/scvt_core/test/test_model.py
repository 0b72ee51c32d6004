"""S-CVT model (eqs. 1-3, 11-14) against the paper's closed forms and against itself."""
import dataclasses
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from scvt_core import model
from scvt_core.params import load_parameters

P = load_parameters().scvt
angles = st.floats(-1.5, 1.5, allow_nan=False)
forces = st.floats(-50.0, 50.0, allow_nan=False)


def test_yaml_and_defaults_agree():
    assert P == load_parameters().scvt


def test_speed_ratio_neutral_forward_reverse():
    assert model.speed_ratio(0.0, P) == 0.0
    assert model.speed_ratio(0.3, P) > 0
    assert model.speed_ratio(-0.3, P) == pytest.approx(-model.speed_ratio(0.3, P))
    q = dataclasses.replace(P, input_contact_radius=0.03, output_contact_radius=0.015)
    assert model.speed_ratio(math.pi / 4, q) == pytest.approx(2.0)
    assert model.torque_ratio(math.pi / 4, q) == pytest.approx(0.5)


def test_torque_ratio_neutral_is_infinite_not_an_error():
    assert model.torque_ratio(0.0, P) == math.inf
    arr = model.torque_ratio(np.array([0.0, 0.5]), P)
    assert np.isinf(arr[0]) and np.isfinite(arr[1])


@given(angles.filter(lambda x: abs(x) > 1e-6))
def test_ideal_transmission_power_balance(theta):
    # eq. 1 x eq. 2 = 1: the S-CVT conserves power
    assert model.speed_ratio(theta, P) * model.torque_ratio(theta, P) == pytest.approx(1.0)


@given(angles)
def test_angle_for_ratio_inverts_eq1(theta):
    r = model.speed_ratio(theta, P)
    assert model.variator_angle_for_ratio(r, P) == pytest.approx(theta, abs=1e-12)


def test_angle_for_ratio_reverse_neutral_and_errors():
    assert model.variator_angle_for_ratio(0.0, P) == 0.0
    assert model.variator_angle_for_ratio(-0.5, P) < 0
    with pytest.raises(ValueError, match='finite'):
        model.variator_angle_for_ratio(math.nan, P)
    with pytest.raises(ValueError, match='finite'):
        model.variator_angle_for_ratio(np.array([0.1, np.inf]), P)
    lo, hi = model.ratio_limits(P)
    with pytest.raises(ValueError, match='reachable range'):
        model.variator_angle_for_ratio(hi * 1.01, P, strict=True)
    assert model.variator_angle_for_ratio(hi * 0.99, P, strict=True) < P.variator_angle_max
    np.testing.assert_allclose(model.variator_angle_for_ratio(np.array([lo, hi]), P),
                               [P.variator_angle_min, P.variator_angle_max])


def test_traction_limit_paper_example():
    assert model.traction_limit(P) == pytest.approx(1.962)   # 0.02 m * 0.1 * 981 N
    assert model.traction_limit(P, radius=0.01) == pytest.approx(0.981)
    with pytest.raises(ValueError):
        model.traction_limit(P, radius=-1.0)


def test_slip_check():
    assert model.slip_check(1.0, P) == (False, pytest.approx(1 - 1.0 / 1.962))
    slips, margin = model.slip_check(-2.5, P)
    assert slips and margin < 0
    slips, margin = model.slip_check(math.nan, P)
    assert not slips and math.isnan(margin)
    assert model.slip_check(math.inf, P)[0]


def test_traction_check_operating_point():
    # 0.05 Nm input torque at the input disc: far from the limit
    ok = model.traction_check(0.05 / P.input_contact_radius, 1.0, P)
    assert not ok.slips and 0 < ok.margin < 1
    # an output force that needs 2 x 2.2 Nm on the two output discs slips
    bad = model.traction_check(1.0, 2 * 2.2 / P.output_contact_radius, P)
    assert bad.slips and bad.output_margin < 0 and bad.margin == bad.output_margin


def test_determinant_matches_paper_closed_form():
    assert model.shift_determinant(P) == pytest.approx(model.shift_determinant_closed_form(P),
                                                       rel=1e-12)
    assert model.shift_determinant(P) == pytest.approx(np.linalg.det(model.shift_matrix(P)))
    assert model.shift_determinant(P) > 0


@settings(max_examples=50)
@given(st.floats(1e-7, 1e-4), st.floats(1e-7, 1e-4), st.floats(1e-5, 1e-2),
       st.floats(1e-3, 1.0), st.floats(1e-3, 0.05), st.floats(0.005, 0.1))
def test_determinant_closed_form_any_parameters(i_a, i_v, i_s, m, eps, r):
    q = dataclasses.replace(P, actuator_inertia=i_a, variator_inertia=i_v, sphere_inertia=i_s,
                            variator_mass=m, eccentric_distance=eps, sphere_radius=r)
    assert model.shift_determinant(q) == pytest.approx(model.shift_determinant_closed_form(q),
                                                       rel=1e-9)
    assert model.shift_determinant(q) > 0


@given(angles, st.floats(-5, 5), forces, forces)
def test_shift_dynamics_solves_eq3(theta, fs, fi, fo):
    a = model.shift_matrix(P)
    acc = np.array(model.shift_dynamics(theta, 0.0, fs, fi, fo, P))
    rhs = np.array([fs, fi * math.cos(theta) - fo * math.sin(theta)])
    np.testing.assert_allclose(a @ acc, rhs, rtol=1e-9, atol=1e-9)


@given(angles, forces, forces)
def test_phase_identity_eq12(theta, fi, fo):
    # F_o sin x - F_i cos x = rho sin(x - phi) with phi = atan2(F_i, F_o)
    rho = model.force_magnitude(fi, fo)
    lhs = fo * math.sin(theta) - fi * math.cos(theta)
    assert lhs == pytest.approx(rho * math.sin(theta - model.phase_angle(fi, fo)), abs=1e-9)


@given(forces, forces)
def test_equilibrium_angle_is_an_equilibrium_in_range(fi, fo):
    phi = model.equilibrium_angle(fi, fo)
    assert -math.pi / 2 < phi <= math.pi / 2
    # second row of eq. 3 balanced: F_i cos(phi) = F_o sin(phi), so theta_ddot = 0 at F_s = 0
    assert model.sphere_load(phi, fi, fo) == pytest.approx(
        0.0, abs=1e-12 * (1 + abs(fi) + abs(fo)))
    if fo > 1e-6:
        assert phi == pytest.approx(math.atan(fi / fo))
        assert phi == pytest.approx(model.phase_angle(fi, fo))


def test_equilibrium_angle_paper_case_and_degenerate():
    assert model.equilibrium_angle(1.0, 1.0) == pytest.approx(math.pi / 4)
    assert model.equilibrium_angle(0.0, 0.0) == 0.0
    assert model.equilibrium_angle(1.0, 0.0) == pytest.approx(math.pi / 2)
    assert model.equilibrium_angle(1.0, -1.0) == pytest.approx(-math.pi / 4)  # reverse


def test_jacobian_saddle_real_opposite_eigenvalues():
    for fi, fo in ((1.0, 1.0), (0.3, 2.0), (5.0, 0.1)):
        jac = model.jacobian(fi, fo, P)
        c = model.shift_coefficients(P)
        rho = math.hypot(fi, fo)
        np.testing.assert_allclose(jac, [[0, 1], [c.a12 / c.det * rho, 0]], rtol=1e-12)
        ev = model.jacobian_eigenvalues(fi, fo, P)
        assert np.all(np.abs(ev.imag) < 1e-12)
        assert ev[0].real == pytest.approx(-ev[1].real) and ev[1].real > 0
        assert ev[1].real == pytest.approx(math.sqrt(c.a12 / c.det * rho))


def test_jacobian_matches_finite_difference():
    fi, fo = 1.0, 1.0
    phi = model.equilibrium_angle(fi, fo)
    h = 1e-6
    fd = (model.shift_dynamics(phi + h, 0, 0, fi, fo, P)[0]
          - model.shift_dynamics(phi - h, 0, 0, fi, fo, P)[0]) / (2 * h)
    assert fd == pytest.approx(model.jacobian(fi, fo, P)[1, 0], rel=1e-6)


def test_open_loop_runs_away_from_equilibrium():
    # a small offset from phi grows (saddle): the variator needs feedback
    from scvt_core.control import simulate_shift
    phi = model.equilibrium_angle(1.0, 1.0)
    r = simulate_shift(P, None, 3.0, phi + 1e-3, reference=lambda t: (phi, 0.0, 0.0))
    assert not math.isnan(r.diverged_at)

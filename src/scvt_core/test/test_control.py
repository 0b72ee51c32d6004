"""Shift control law (eqs. 23-28), supervisor, and the paper's tracking test (Figs. 9-10)."""
import math

import numpy as np
import pytest

from scvt_core import control, model
from scvt_core.control import (CASE_A, CASE_B, Gains, gains_from_natural_frequency,
                               paper_reference, settling_time, ShiftControlLaw, ShiftSupervisor,
                               simulate_shift, SupervisorState, validate_gains)
from scvt_core.params import load_parameters

P = load_parameters().scvt
TH0 = control.PAPER_INITIAL_ANGLE


# -- gains ------------------------------------------------------------------------------

def test_table1_gains_are_critically_damped():
    assert CASE_A == Gains(100.0, 20.0)
    assert CASE_B.k1 == 50.0 and CASE_B.k2 == pytest.approx(10 * math.sqrt(2))
    for g in (CASE_A, CASE_B):
        assert g.zeta == pytest.approx(1.0)
    assert gains_from_natural_frequency(10.0, 1.0) == CASE_A
    g = gains_from_natural_frequency(math.sqrt(50.0))
    assert g.k1 == pytest.approx(CASE_B.k1) and g.k2 == pytest.approx(CASE_B.k2)


@pytest.mark.parametrize('gains, match', [
    (Gains(-1.0, 20.0), 'k1'), (Gains(100.0, 0.0), 'k2'), (Gains(100.0, -3.0), 'k2'),
    (Gains(math.nan, 20.0), 'finite'), (Gains(100.0, math.inf), 'finite'),
    (Gains('x', 1.0), 'number'),
])
def test_validate_gains_refuses_unstable_or_nonsense(gains, match):
    with pytest.raises(ValueError, match=match):
        validate_gains(gains)


def test_validate_gains_loop_rate():
    validate_gains(CASE_A, loop_period=1e-3)
    with pytest.raises(ValueError, match='too fast'):
        validate_gains(Gains(1e6, 2e3), loop_period=1e-3)
    with pytest.raises(ValueError):
        gains_from_natural_frequency(-1.0)
    with pytest.raises(ValueError):
        ShiftControlLaw(P, case='C')


# -- law --------------------------------------------------------------------------------

def test_law_linearizes_the_error_dynamics():
    # with the law in the loop, theta_ddot = nu exactly (eq. 27)
    law = ShiftControlLaw(P)
    for th, thd, fi, fo, td, tdd, tddd in [(0.7, 0.1, 1.0, 1.0, 0.74, 0.5, -1.0),
                                           (-0.3, -0.2, 2.0, 0.5, -0.2, 0.0, 0.0),
                                           (0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]:
        out = law.compute(th, thd, fi, fo, td, tdd, tddd)
        assert not out.saturated
        acc, _ = model.shift_dynamics(th, thd, out.shifting_force, fi, fo, P)
        expected = tddd - 100.0 * (th - td) - 20.0 * (thd - tdd)
        assert acc == pytest.approx(expected, rel=1e-9, abs=1e-9)
        assert out.nu == pytest.approx(expected)
        assert out.error == pytest.approx(th - td)
        assert out.phi == pytest.approx(model.equilibrium_angle(fi, fo))


def test_law_equivalent_to_phi_form_of_eq23():
    law = ShiftControlLaw(P)
    c = model.shift_coefficients(P)
    th, fi, fo = 0.6, 1.3, 0.8
    out = law.compute(th, 0.0, fi, fo, 0.5)
    rho, phi = math.hypot(fi, fo), model.phase_angle(fi, fo)
    eq23 = c.det / c.a22 * (out.nu - c.a12 / c.det * rho * math.sin(th - phi))
    assert out.shifting_force == pytest.approx(eq23)


def test_force_saturation_reported():
    law = ShiftControlLaw(P, force_limit=0.2)
    out = law.compute(0.0, 0.0, 1.0, 1.0, 1.0)
    assert out.saturated and 'force' in out.limits
    assert out.shifting_force == pytest.approx(0.2) and abs(out.shifting_force_demand) > 0.2


def test_angle_and_rate_limits():
    law = ShiftControlLaw(P)
    out = law.compute(1.0, 0.0, 1.0, 1.0, 2.0, 0.0, 0.0)
    assert 'angle' in out.limits and out.theta_d == pytest.approx(P.variator_angle_max)
    out = law.compute(0.5, 0.0, 1.0, 1.0, 0.5, 50.0, 0.0)
    assert 'rate' in out.limits and out.error_rate == pytest.approx(-P.variator_rate_max)
    # moving faster than the rate limit: the demand may only slow it down
    out = law.compute(-0.5, P.variator_rate_max + 1.0, 1.0, 1.0, 1.0, 0.0, 0.0)
    assert 'rate' in out.limits and out.nu == pytest.approx(-20.0 * 1.0)
    out = law.compute(0.0, 0.0, 1.0, 1.0, 0.1)
    assert not out.saturated and out.limits == ()


# -- the paper's tracking test (Figs. 9-10) ---------------------------------------------

def _paper_run(gains, control_period=0.0, lookahead=0.0, t_end=4.0):
    law = ShiftControlLaw(P, gains, lookahead=lookahead)
    return simulate_shift(P, law, t_end, TH0, 0.0, 1.0, 1.0, control_period=control_period)


def test_paper_reference_plus_phi_starts_next_to_42_degrees():
    td, tdd, tddd = paper_reference(0.0, math.pi / 4)
    assert math.degrees(td) == pytest.approx(42.43, abs=0.01)
    assert abs(TH0 - td) < 0.01
    h = 1e-6
    assert (paper_reference(h, 0.3)[0] - paper_reference(-h, 0.3)[0]) / (2 * h) == \
        pytest.approx(paper_reference(0.0, 0.3)[1])


@pytest.mark.parametrize('case, gains, paper_time, lo, hi', [
    ('A', CASE_A, 0.7, 0.6, 0.9), ('B', CASE_B, 1.2, 0.9, 1.3)])
def test_paper_tracking_critically_damped(case, gains, paper_time, lo, hi):
    r = _paper_run(gains)
    e = r.error
    e0, de0 = e[0], 0.0 - paper_reference(0.0, math.pi / 4)[1]
    wn = gains.omega_n
    # the error follows e(t) = (e0 + (de0 + wn e0) t) exp(-wn t) (eq. 27 with zeta = 1)
    analytic = (e0 + (de0 + wn * e0) * r.t) * np.exp(-wn * r.t)
    np.testing.assert_allclose(e, analytic, atol=2e-6)
    # no overshoot: the error never changes sign (it starts negative)
    assert e0 < 0 and np.all(e <= 1e-9)
    t_peak = settling_time(r.t, e, 0.01, 'peak')
    t_init = settling_time(r.t, e, 0.01, 'initial')
    print(f'\ncase {case}: e0 = {e0:.4f} rad, peak {e.min():.4f} rad; 1 % of peak after '
          f'{t_peak:.3f} s, 1 % of e0 after {t_init:.3f} s (paper: about {paper_time} s)')
    assert lo < t_peak < hi
    assert abs(r.error[r.t > 2.0]).max() < 1e-4
    assert not r.saturated.any()


def test_case_a_faster_than_case_b():
    ta = settling_time(*(lambda r: (r.t, r.error))(_paper_run(CASE_A)), 0.01, 'peak')
    tb = settling_time(*(lambda r: (r.t, r.error))(_paper_run(CASE_B)), 0.01, 'peak')
    assert tb / ta == pytest.approx(math.sqrt(2), rel=0.05)


def test_paper_shifting_effort_in_fig10b_range():
    r = _paper_run(CASE_A, t_end=10.0)
    print(f'\nF_s range {r.shifting_force.min():.3f} .. {r.shifting_force.max():.3f} N '
          '(Fig. 10b: about -0.2 .. 0.6 N)')
    assert -0.3 < r.shifting_force.min() < 0 < 0.4 < r.shifting_force.max() < 0.7


def test_sampled_1khz_loop_with_lookahead():
    # the node's loop: F_s held for 1 ms. Without compensation the half-period delay
    # leaves a ~1 mrad tracking error; a T/2 lookahead removes most of it.
    plain = _paper_run(CASE_A, control_period=1e-3)
    comp = _paper_run(CASE_A, control_period=1e-3, lookahead=5e-4)
    tail_plain = abs(plain.error[plain.t > 2]).max()
    tail_comp = abs(comp.error[comp.t > 2]).max()
    print(f'\n1 kHz ZOH residual error: {tail_plain:.2e} rad plain, {tail_comp:.2e} rad with '
          'T/2 lookahead')
    assert tail_comp < tail_plain / 10
    assert tail_comp < 1e-4


def test_open_loop_from_same_initial_state_diverges():
    r = simulate_shift(P, None, 10.0, TH0, 0.0, 1.0, 1.0)
    # theta0 = 42 deg < phi = 45 deg: the saddle pushes it away, to the end of the range
    assert not math.isnan(r.diverged_at) and r.diverged_at < 2.0
    idx = np.nonzero(np.isfinite(r.theta))[0][-1]
    assert r.theta[idx] < -math.pi / 2 + 0.1


# -- supervisor -------------------------------------------------------------------------

def _sup():
    return ShiftSupervisor(P, state_timeout=0.05, reference_timeout=0.1, force_timeout=0.05)


def test_supervisor_idle_until_inputs_then_runs():
    s = _sup()
    d = s.decide(0.0)
    assert d.hold and d.state == SupervisorState.IDLE
    assert s.update_state(0.0, 0.3, 0.0) is None
    assert s.decide(0.001).state == SupervisorState.IDLE   # no reference
    assert s.update_reference(0.0, False, 0.4) is None
    assert s.decide(0.001).hold                             # no forces
    assert s.update_forces(0.0, 1.0, 1.0) is None
    d = s.decide(0.001)
    assert not d.hold and d.state == SupervisorState.RUNNING


def _running():
    s = _sup()
    s.update_state(0.0, 0.3, 0.0)
    s.update_reference(0.0, True, 0.4, 0.1, 0.0)
    s.update_forces(0.0, 1.0, 1.0)
    return s


def test_supervisor_stale_state_holds_and_recovers():
    s = _running()
    s.update_reference(0.06, True, 0.4)
    s.update_forces(0.06, 1.0, 1.0)
    d = s.decide(0.06)
    assert d.hold and d.state == SupervisorState.STALE and 'scvt/state' in d.reason
    s.update_state(0.07, 0.3, 0.0)
    assert not s.decide(0.07).hold


def test_sample_time_by_age_with_clock_mismatch_fallback():
    st = control.sample_time
    assert st(100.0, 0.004) == (pytest.approx(99.996), True)
    assert st(100.0, -0.002) == (100.0, True)            # publisher clock a bit ahead
    assert st(100.0, 5.0) == (95.0, True)
    for age in (1.8e9, -1.8e9, math.nan, math.inf):      # stamps on another clock
        assert st(100.0, age) == (100.0, False)


def test_supervisor_late_arriving_samples_are_stale():
    """
    A backlog that keeps arriving is as stale as a feed that stopped.

    Given the samples' own times (sample_time), the supervisor holds on 100 ms old states
    that arrive every millisecond, and runs again on fresh ones.
    """
    s = _running()
    for k in range(1, 200):
        now = 0.001 * k
        t_sample, same = control.sample_time(now, 0.100)
        assert same
        s.update_state(t_sample, 0.3, 0.0)
        s.update_reference(now, True, 0.4)
        s.update_forces(now, 1.0, 1.0)
    d = s.decide(0.199)
    assert d.hold and d.state == SupervisorState.STALE and '100 ms' in d.reason
    s.update_state(control.sample_time(0.2, 0.002)[0], 0.3, 0.0)
    s.update_reference(0.2, True, 0.4)
    assert not s.decide(0.2).hold


def test_supervisor_stale_tracking_reference_but_not_regulation():
    s = _running()
    for t in (0.05, 0.1, 0.15):
        s.update_state(t, 0.3, 0.0)
        s.update_forces(t, 1.0, 1.0)
    d = s.decide(0.15)
    assert d.hold and d.state == SupervisorState.STALE and 'reference' in d.reason
    s.update_reference(0.15, False, 0.4)     # a regulation target does not go stale
    for t in (0.3, 0.6):
        s.update_state(t, 0.3, 0.0)
        s.update_forces(t, 1.0, 1.0)
    assert not s.decide(0.6).hold


@pytest.mark.parametrize('bad', [(math.nan, 0.0), (0.3, math.inf), (2.0, 0.0), (0.3, 1e3)])
def test_supervisor_rejects_bad_state(bad):
    s = _running()
    reason = s.update_state(0.01, *bad)
    assert reason
    d = s.decide(0.01)
    assert d.hold and d.state == SupervisorState.FAULT
    assert s.state == (0.3, 0.0)                 # last good state kept
    s.update_state(0.02, 0.31, 0.0)
    assert not s.decide(0.02).hold


@pytest.mark.parametrize('bad', [(math.nan, 0, 0), (0.3, math.inf, 0), (0.3, 0, math.nan),
                                 (3.0, 0, 0), (-2.0, 0, 0), (0.3, 1e4, 0)])
def test_supervisor_rejects_bad_reference(bad):
    s = _running()
    assert s.update_reference(0.01, True, *bad)
    s.update_state(0.01, 0.3, 0.0)
    d = s.decide(0.01)
    assert d.hold and d.state == SupervisorState.FAULT and 'reference' in d.reason
    assert s.rejected == 1
    s.update_reference(0.02, True, 0.4)
    assert not s.decide(0.02).hold


def test_supervisor_forces_and_hold_request():
    s = _running()
    s.update_state(0.01, 0.3, 0.0)
    assert s.update_forces(0.01, math.nan, 1.0)
    assert not s.decide(0.01).hold          # last good forces still fresh
    s.update_state(0.07, 0.3, 0.0)
    s.update_reference(0.07, True, 0.4)
    d = s.decide(0.07)
    assert d.hold and 'force' in d.reason
    assert not s.decide(0.07, need_forces=False).hold
    s.set_hold(True)
    d = s.decide(0.07, need_forces=False)
    assert d.hold and 'hold requested' in d.reason
    s.set_hold(False)
    assert not s.decide(0.07, need_forces=False).hold


def test_supervisor_bad_timeouts():
    with pytest.raises(ValueError):
        ShiftSupervisor(P, state_timeout=0.0)
    with pytest.raises(ValueError):
        ShiftSupervisor(P, reference_timeout=math.nan)


def test_plot_script_writes_figures(tmp_path, capsys):
    from mosts_analysis.plots import shift_tracking
    assert shift_tracking.main([str(tmp_path), '--t-end', '2.0']) == 0
    for name in ('fig9_shift_tracking.png', 'fig10_error_control.png'):
        f = tmp_path / name
        assert f.is_file() and f.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    out = capsys.readouterr().out
    assert 'case A' in out and 'overshoot False' in out
    with pytest.raises(SystemExit):
        shift_tracking.main([str(tmp_path), '--t-end', '-1'])


def test_advance_reference_is_exact_for_constant_acceleration():
    from scvt_core.control import advance_reference
    # theta_d(t) = 0.1 + 0.2 t + 0.5 (-0.4) t^2 sampled at t = 0, advanced by 4 ms
    th, thd = advance_reference(0.1, 0.2, -0.4, 0.004)
    assert th == pytest.approx(0.1 + 0.2 * 0.004 - 0.2 * 0.004 ** 2, abs=1e-15)
    assert thd == pytest.approx(0.2 - 0.4 * 0.004, abs=1e-15)
    assert advance_reference(0.3, -1.0, 2.0, 0.0) == (0.3, -1.0)

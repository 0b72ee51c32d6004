"""
Loss identification from a recorded run: the plant's loss parameters behind its current.

The loss parameters are those that make the model's armature current (:mod:`.fit_model`)
match the recorded one.

Pure Python (numpy/scipy). Parameters (dotted names of config/mosts.yaml):

    scvt.spin_mu_static, scvt.mu_kinetic, scvt.stribeck_velocity   spin law, eq. 4
    motor.friction_torque                                          bearing friction
    vehicle.load_torque                                            only when asked
    motor.armature_resistance                                      copper

Method. Two least-squares problems on the recorded current, one per balance:

* mechanical (the torque balance at the input shaft, :func:`.fit_model.
  mechanical_current`): the model is linear in friction_torque, mu_kinetic,
  spin_mu_static - mu_kinetic and load_torque for a given Stribeck velocity (the
  plant's spin law is linear in both mu's, the Coulomb laws in their magnitudes), so
  the linear ones are solved by bounded linear least squares for each Stribeck
  velocity and the velocity by a search over its logarithm (variable projection). The
  basis columns are the plant's own functions evaluated at two parameter sets; the
  full model at the result is checked against them.
* electrical (:func:`.fit_model.electrical_current`): 1/R_a by linear least squares.

Identifiability. The Jacobian of the predicted current with respect to the parameters,
each column scaled by the parameter's magnitude (the current's change per 100 %
change), gives the covariance of the least-squares estimate through its singular value
decomposition, with the residual's RMS σ inflated by its autocorrelation time τ
(samples) into an effective noise σ√τ: the residual of a sampled, filtered run is not
white. A parameter is identifiable when its 95 % confidence half-width is within
DIRECTION_TOLERANCE (5 %) of its value; it is then estimated by its least-squares value.
The others are not invented: they move from the given values only along the directions
of their own sub-problem (the identified ones held) whose 95 % half-width is within the
same 5 % (the combination the run pins down, e.g. the constant torque that the bearing
friction and the kinetic spin friction share), refined by least squares in that
subspace; the result names the parameters each is confounded with (correlation of the
estimates >= 0.9) and the size of its effect against the residual.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from scipy.optimize import least_squares, lsq_linear, minimize_scalar

from . import fit_model as fm
from .fit_model import FitError

__all__ = ['FitError', 'ParameterFit', 'FitResult', 'fit_run', 'fit_bag', 'load_fit_data',
           'PARAMETERS', 'DEFAULT_FREE', 'LOAD', 'DIRECTION_TOLERANCE',
           'autocorrelation_time']

MU_S, MU_K, V_STR = 'scvt.spin_mu_static', 'scvt.mu_kinetic', 'scvt.stribeck_velocity'
FRICTION, R_A, LOAD = 'motor.friction_torque', 'motor.armature_resistance', 'vehicle.load_torque'
# name -> (smallest scale: a magnitude below it counts as this, unit)
PARAMETERS = {MU_S: (1e-3, '-'), MU_K: (1e-3, '-'), V_STR: (1e-4, 'm/s'),
              FRICTION: (1e-3, 'Nm'), LOAD: (1e-2, 'Nm'), R_A: (1e-3, 'ohm')}
MECHANICAL = (MU_S, MU_K, V_STR, FRICTION, LOAD)
DEFAULT_FREE = (MU_S, MU_K, V_STR, FRICTION, R_A)
DIRECTION_TOLERANCE = 0.05
V_RANGE = (1e-5, 10.0)          # Stribeck velocities searched [m/s]


@dataclass
class ParameterFit:
    name: str
    unit: str
    given: float                 # the value of the parameter file the fit started from
    value: float                 # the estimate written (given where the run is silent)
    least_squares: float         # the unconstrained least-squares value
    identifiable: bool
    stderr: float                # standard error of the least-squares value [unit]
    ci95: float                  # its 95 % half-width [unit]
    sensitivity: float           # RMS change of the current, 10 % change of the estimate [A]
    unresolved_share: float      # not identifiable: its share in the unresolved directions
    reason: str = ''

    @property
    def relative_ci(self) -> float:
        return self.ci95 / abs(self.least_squares) if self.least_squares else math.inf


@dataclass
class BlockFit:
    """One balance's least squares: its samples, residual and directions."""

    name: str                    # 'mechanical' | 'electrical'
    names: list
    samples: int
    rms: float                   # residual RMS [A]
    tau: float                   # residual autocorrelation time [samples]
    singular_values: list        # of the scaled Jacobian [A]
    condition: float
    directions: list             # of the not identifiable parameters' sub-problem:
    #                              [(ci95 fraction, resolved, {name: loading})]
    model_check: float = 0.0     # max |full model - fitted basis model| [A]


@dataclass
class FitResult:
    parameters: dict             # name -> ParameterFit
    params: object               # MostsParams with the estimates
    given: object                # MostsParams the fit started from
    blocks: list
    samples: int
    duration: float
    excluded: dict
    notes: list = field(default_factory=list)
    theta_range: tuple = (0.0, 0.0)

    @property
    def identified(self) -> list:
        return [n for n, p in self.parameters.items() if p.identifiable]

    @property
    def unidentified(self) -> list:
        return [n for n, p in self.parameters.items() if not p.identifiable]


def _get(params, name):
    g, k = name.split('.')
    return float(getattr(getattr(params, g), k))


def _set(params, values: dict):
    groups: dict = {}
    for name, v in values.items():
        g, k = name.split('.')
        groups.setdefault(g, {})[k] = float(v)
    return params.replace(**groups)


def autocorrelation_time(r, max_lag: int | None = None) -> float:
    """
    Return the integrated autocorrelation time of ``r`` [samples].

    It is 1 + 2 Σ ρ_k summed while ρ_k stays above 0.05 (at least 1).
    """
    r = np.asarray(r, float) - np.mean(r)
    n = r.size
    if n < 4 or not np.any(r):
        return 1.0
    f = np.fft.rfft(r, 2 * n)
    ac = np.fft.irfft(f * np.conj(f))[:n]
    ac /= ac[0]
    max_lag = n // 4 if max_lag is None else max_lag
    tau = 1.0
    for k in range(1, max_lag):
        if ac[k] < 0.05:
            break
        tau += 2.0 * ac[k]
    return float(tau)


# ------------------------------------------------------------------ the mechanical model
class _Mechanical:
    """
    The torque balance as K + Σ (parameter x basis).

    The bases come from the plant's own functions; the spin law's static part B(V) is cached per
    Stribeck velocity.
    """

    def __init__(self, d, given, form):
        self.d, self.given, self.form = d, given, form
        s = d.mech
        self.sel = s
        self.y = given.motor.torque_constant * d.current[s]
        sp = given.scvt
        self.a = sp.mu_kinetic
        p_kin = given.replace(scvt={'spin_mu_static': self.a})
        self.A = fm.spin_torque(d, p_kin.scvt, form, s) / self.a
        t0 = fm.wheel_torque(d, given.replace(vehicle={'load_torque': 0.0}), sel=s)
        self.L = fm.wheel_torque(d, given.replace(vehicle={'load_torque': 1.0}), sel=s) - t0
        self.F = fm.friction_torque(d, given.replace(motor={'friction_torque': 1.0}).motor, s)
        self.K = given.motor.equivalent_inertia * d.domega[s] + t0
        self._B = {}

    def B(self, v):
        key = float(v)
        if key not in self._B:
            p = self.given.replace(scvt={'spin_mu_static': 2.0 * self.a,
                                         'stribeck_velocity': key})
            ts = fm.spin_torque(self.d, p.scvt, self.form, self.sel)
            self._B[key] = (ts - self.a * self.A) / self.a
        return self._B[key]

    def torque(self, p: dict):
        return (self.K + p[FRICTION] * self.F + p[MU_K] * self.A
                + (p[MU_S] - p[MU_K]) * self.B(p[V_STR]) + p[LOAD] * self.L)

    def residual(self, p: dict):
        return (self.torque(p) - self.y) / self.given.motor.torque_constant

    def solve_linear(self, p0: dict, free, v):
        """
        Return the best linear parameters for Stribeck velocity ``v``: (values, cost).

        T_spin = mu_k A + (mu_s - mu_k) B(v): with both mu's free the unknowns are mu_k and
        mu_s - mu_k >= 0; with one of them given, the other's column.
        """
        B = self.B(v)
        mk, ms = p0[MU_K], p0[MU_S]
        both = MU_S in free and MU_K in free
        if both:
            spin_cols, offset = [(MU_K, self.A, 1e-9, np.inf), ('dmu', B, 0.0, np.inf)], 0.0
        elif MU_K in free:
            spin_cols, offset = [(MU_K, self.A - B, 1e-9, ms)], ms * B
        elif MU_S in free:
            spin_cols, offset = [('dmu', B, 0.0, np.inf)], mk * self.A
        else:
            spin_cols, offset = [], mk * self.A + (ms - mk) * B
        cols = [(k, c, 0.0, np.inf) for k, c in ((FRICTION, self.F), (LOAD, self.L))
                if k in free] + spin_cols
        y = self.y - self.K - offset - sum(p0[k] * c
                                           for k, c in ((FRICTION, self.F), (LOAD, self.L))
                                           if k not in free)
        out = dict(p0)
        out[V_STR] = float(v)
        if cols:
            X = np.stack([c[1] for c in cols], 1)
            sc = np.maximum(np.sqrt(np.mean(X * X, 0)), 1e-300)
            lo = np.array([c[2] for c in cols]) * sc
            hi = np.array([c[3] for c in cols]) * sc
            z = lsq_linear(X / sc, y, bounds=(lo, hi), method='bvls').x / sc
            vals = {c[0]: float(x) for c, x in zip(cols, z)}
            for k in (FRICTION, LOAD, MU_K):
                if k in vals:
                    out[k] = vals[k]
            if 'dmu' in vals:
                out[MU_S] = out[MU_K] + vals['dmu']
        r = self.residual(out)
        return out, float(r @ r)

    def solve(self, p0: dict, free):
        if V_STR not in free:
            return self.solve_linear(p0, free, p0[V_STR])[0]
        lv0 = math.log10(p0[V_STR])
        grid = np.clip(np.linspace(lv0 - 2.0, lv0 + 2.0, 13), *np.log10(V_RANGE))
        costs = [self.solve_linear(p0, free, 10 ** g)[1] for g in grid]
        k = int(np.argmin(costs))
        a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        if b > a:
            r = minimize_scalar(lambda g: self.solve_linear(p0, free, 10 ** g)[1],
                                bounds=(a, b), method='bounded', options={'xatol': 1e-4})
            g = r.x if r.fun <= costs[k] else grid[k]
        else:
            g = grid[k]
        return self.solve_linear(p0, free, 10 ** g)[0]


# ------------------------------------------------------------------ identifiability
def _svd(Js, r):
    """SVD of the scaled Jacobian and the residual's effective noise σ√τ."""
    rms = float(np.sqrt(np.mean(r * r))) if len(r) else 0.0
    tau = autocorrelation_time(r)
    _U, S, Vt = np.linalg.svd(Js, full_matrices=False)
    return rms, tau, rms * math.sqrt(tau), S, Vt


def _variances(S, Vt, sig_e):
    """Covariance of the scaled parameters, sig_e^2 V S^-2 V^T (inf along S = 0)."""
    with np.errstate(divide='ignore', invalid='ignore'):
        inv = np.where(S > 0, 1.0 / np.where(S > 0, S, 1.0), np.inf)
        W = Vt * inv[:, None]
        W = np.where(np.isfinite(W), W, np.where(Vt == 0, 0.0, np.inf))
        return sig_e ** 2 * (W.T @ W)


def _jacobian(fun, p: dict, names, scales, base):
    cols = []
    for nm, sc in zip(names, scales):
        h = 1e-4 * sc if nm != V_STR else 1e-3 * p[nm]
        q = dict(p)
        q[nm] = p[nm] + h
        cols.append((fun(q) - base) / h * sc)
    return np.stack(cols, 1)


def _scales(names, given: dict, ls: dict):
    return np.array([max(abs(given[n]), abs(ls[n]), PARAMETERS[n][0]) for n in names])


def _block(name, fun, given: dict, p_ls: dict, names, refine):
    """
    Compute the confidences, the estimate and the per-parameter figures of one sub-problem.

    Confidence of each parameter at the least-squares solution; the estimate (the identifiable
    ones at their least-squares values, the others moved from the given values along the
    resolved directions of their own sub-problem only); per-parameter figures.
    """
    sc = _scales(names, given, p_ls)
    r_ls = fun(p_ls)
    Js = _jacobian(fun, p_ls, names, sc, r_ls)
    rms, tau, sig_e, S, Vt = _svd(Js, r_ls)
    C = _variances(S, Vt, sig_e)
    n = len(r_ls)
    out, est = {}, dict(given)
    with np.errstate(divide='ignore', invalid='ignore'):
        sd = np.sqrt(np.diag(C))
        corr = C / np.outer(sd, sd)
    for j, nm in enumerate(names):
        ci = 1.96 * sd[j] * sc[j]
        ok = bool(np.isfinite(ci) and abs(p_ls[nm]) > 0 and ci <= DIRECTION_TOLERANCE
                  * abs(p_ls[nm]))
        partners = [names[m] for m in range(len(names))
                    if m != j and np.isfinite(corr[j, m]) and abs(corr[j, m]) >= 0.9]
        out[nm] = {'ls': p_ls[nm], 'stderr': sd[j] * sc[j], 'ci95': ci, 'identifiable': ok,
                   'partners': partners}
        if ok:
            est[nm] = p_ls[nm]
    rest = [nm for nm in names if not out[nm]['identifiable']]
    dirs = []
    if rest:
        idx = [names.index(nm) for nm in rest]
        _r, _t, _s, S2, Vt2 = _svd(Js[:, idx], r_ls)
        with np.errstate(divide='ignore'):
            ci_dir = np.where(S2 > 0, 1.96 * sig_e / np.where(S2 > 0, S2, 1.0), np.inf)
        res = ci_dir <= DIRECTION_TOLERANCE
        dirs = [(float(c), bool(k), {nm: float(v) for nm, v in zip(rest, Vt2[i])})
                for i, (c, k) in enumerate(zip(ci_dir, res))]
        VR = Vt2[res].T
        if VR.shape[1]:
            sr = sc[idx]
            u = np.array([(p_ls[nm] - given[nm]) / s for nm, s in zip(rest, sr)])
            est = refine(rest, VR, sr, VR.T @ u, est)
        for i, nm in enumerate(rest):
            out[nm]['share'] = float(np.sqrt(np.sum(Vt2[~res, i] ** 2))) if (~res).any() else 0.0
    r = fun(est)
    Jf = _jacobian(fun, est, names, sc, r)
    for j, nm in enumerate(names):
        out[nm].setdefault('share', 0.0)
        out[nm]['value'] = est[nm]
        out[nm]['sens'] = 0.1 * float(np.linalg.norm(Jf[:, j])) / math.sqrt(max(n, 1))
    rms_f = float(np.sqrt(np.mean(r * r))) if len(r) else 0.0
    blk = BlockFit(name, list(names), n, rms_f, tau, [float(x) for x in S],
                   float(S[0] / S[-1]) if S.size and S[-1] > 0 else math.inf, dirs)
    return blk, out, est, {'rms': rms, 'tau': tau}


def _reason(nm, info, stats, d):
    if info['identifiable']:
        return ''
    why = []
    if nm in (MU_S, V_STR) and float(np.max(np.abs(d.theta))) < 1e-3:
        why.append('the variator angle never left 0')
    if nm == LOAD and float(np.max(np.abs(d.wheel))) < 0.1:
        why.append('the wheels never turned')
    if info['partners']:
        why.append('confounded with ' + ', '.join(info['partners'])
                   + ' (correlation >= 0.9: the run moves the current the same way)')
    rel = 100.0 * info['ci95'] / abs(info['ls']) if info['ls'] else math.inf
    ci = (f'+-{rel:.3g} %' if rel < 1000
          else ('beyond +-1000 %' if math.isfinite(rel) else 'unbounded'))
    why.append(f'95 % confidence {ci} of the least-squares value (limit '
               f'{100 * DIRECTION_TOLERANCE:g} %)')
    why.append(f'alone, a 10 % change of the estimate moves the current by '
               f'{info["sens"] * 1e3:.2g} mA RMS; '
               f'residual {stats["rms"] * 1e3:.2g} mA, autocorrelation {stats["tau"]:.0f} '
               'samples')
    return '; '.join(why)


def _clip_mech(p):
    p[MU_K] = max(p[MU_K], 1e-9)
    p[MU_S] = max(p[MU_S], p[MU_K])
    p[V_STR] = min(max(p[V_STR], V_RANGE[0]), V_RANGE[1])
    p[FRICTION], p[LOAD] = max(p[FRICTION], 0.0), max(p[LOAD], 0.0)
    return p


def fit_run(d, given, free=DEFAULT_FREE, form: str = 'polar') -> FitResult:
    """
    Fit the parameters ``free`` (dotted names) to the prepared run ``d``.

    ``d`` comes from :func:`.fit_model.prepare`; the fit starts from ``given`` (MostsParams).
    """
    free = tuple(dict.fromkeys(free))
    unknown = [n for n in free if n not in PARAMETERS]
    if unknown:
        raise FitError(f'cannot fit {unknown}: the fit knows {sorted(PARAMETERS)}')
    g = {n: _get(given, n) for n in PARAMETERS}
    blocks, infos, est = [], {}, dict(g)
    notes = list(d.notes)
    mech = [n for n in MECHANICAL if n in free]
    if mech:
        m = _Mechanical(d, given, form)
        p_ls = m.solve(g, mech)

        def refine(rest, VR, sc, z0, base):
            def f(z):
                p = dict(base)
                for nm, s, du in zip(rest, sc, VR @ z):
                    p[nm] = g[nm] + s * du
                return _clip_mech(p)
            r = least_squares(lambda z: m.residual(f(z)), z0, x_scale='jac',
                              max_nfev=30 * z0.size)
            return f(r.x)
        blk, out, p_hat, stats = _block('mechanical', m.residual, g, p_ls, mech, refine)
        full = fm.mechanical_current(d, _set(given, {n: p_hat[n] for n in mech}), form)
        blk.model_check = (float(np.max(np.abs(full - d.current[d.mech] - m.residual(p_hat))))
                           if full.size else 0.0)
        if blk.model_check > 1e-6:
            notes.append(f'the basis model and the plant functions differ by up to '
                         f'{blk.model_check:.3g} A at the estimate')
        for nm in mech:
            out[nm]['reason'] = _reason(nm, out[nm], stats, d)
        blocks.append(blk)
        infos.update(out)
        est.update({n: p_hat[n] for n in mech})
    if R_A in free:
        e = fm.electrical_current(d, given.replace(motor={'armature_resistance': 1.0}).motor)
        y = d.current[d.elec]
        if not np.any(e):
            raise FitError('the armature voltage equals the back EMF throughout: no current '
                           'to fit the resistance on')
        gcond = float(e @ y / (e @ e))
        if not gcond > 0:
            raise FitError('the recorded current runs against the voltage the model gives it '
                           '(e_a - K_b omega): check the current sign and K_b')
        p_ls = dict(g)
        p_ls[R_A] = 1.0 / gcond

        def fun_e(p):
            return e / p[R_A] - y
        blk, out, p_hat, stats = _block('electrical', fun_e, g, p_ls, [R_A],
                                        lambda rest, VR, sc, z0, base: base)
        out[R_A]['reason'] = _reason(R_A, out[R_A], stats, d)
        blocks.append(blk)
        infos.update(out)
        est[R_A] = p_hat[R_A]
    try:
        fitted = _set(given, {n: est[n] for n in free})
    except ValueError as exc:
        raise FitError(f'the estimate is not a valid parameter set ({exc})') from None
    params = {n: ParameterFit(n, PARAMETERS[n][1], g[n], est[n], infos[n]['ls'],
                              infos[n]['identifiable'], infos[n]['stderr'], infos[n]['ci95'],
                              infos[n]['sens'], infos[n]['share'], infos[n]['reason'])
              for n in free}
    return FitResult(params, fitted, given, blocks, int(d.mech.sum()),
                     float(d.t[-1] - d.t[0]), dict(d.excluded), notes,
                     (float(np.min(d.theta)), float(np.max(d.theta))))


def load_fit_data(bag_path, params, smooth: float = 0.04, max_gap: float = 0.05):
    """Open and decode a bag and prepare it for the fit: (FitData, run, bag)."""
    from .bag.decode import BagDecoder  # noqa: PLC0415
    from .bag.storage import BagError, open_bag  # noqa: PLC0415
    from .run import TOPICS, MissingTopicError, load_run, pick_topic  # noqa: PLC0415
    try:
        bag = open_bag(bag_path)
        if bag.message_count == 0:
            raise FitError(f'{bag_path}: the bag holds no messages')
        dec = BagDecoder(bag)
        run, _info = load_run(bag, params, dec)
    except (BagError, MissingTopicError) as exc:
        raise FitError(str(exc)) from None
    slip = None
    st = pick_topic(bag, dec, *TOPICS['scvt'])
    if st is not None:
        try:
            a = dec.decode(st, ['header.stamp.sec', 'header.stamp.nanosec', 'slip'])
            ns = a.stamp_ns()
            if ns.size and np.all(ns == 0):
                ns = a.log_time.astype(np.int64)
            slip = ((ns - run.t0_ns) * 1e-9, np.asarray(a['slip'], bool))
        except (KeyError, ValueError):
            slip = None
    d = fm.prepare(run, params, smooth=smooth, max_gap=max_gap, slip=slip)
    if bag.truncated or bag.issues:
        d.notes.extend(bag.issues)
    return d, run, bag


def fit_bag(bag_path, params=None, free=DEFAULT_FREE, smooth: float = 0.04,
            form: str = 'polar') -> FitResult:
    """
    Fit a bag: :func:`load_fit_data` and :func:`fit_run`.

    The given values are ``params`` (default config/mosts.yaml).
    """
    from scvt_core.params import load_parameters  # noqa: PLC0415
    params = params or load_parameters()
    d, _run, _bag = load_fit_data(bag_path, params, smooth)
    return fit_run(d, params, free, form)

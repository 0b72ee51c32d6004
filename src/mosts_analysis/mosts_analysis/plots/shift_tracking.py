"""
plot_shift_tracking: analogues of the paper's Figs. 9-10 (shift tracking test).

θ0 = 42°, θ̇0 = 0, F_i = F_o = 1 N held, reference θ_d = (π/3) sin(π t/2 + φ); the
feedback-linearizing law with Table 1's gains, case A and case B, against the model of
eq. 3 (scvt_core.control.simulate_shift, continuous-time law as in the paper, or
``--control-period`` for the sampled loop), plus the open loop from the same state.

    plot_shift_tracking OUT_DIR [--t-end 10] [--control-period 0.001] [--json]

Writes OUT_DIR/fig9_shift_tracking.png (θ_d and θ for both cases, open loop) and
OUT_DIR/fig10_error_control.png (tracking error, first 1.2 s, and F_s) and prints the
settling figures.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np


def run(t_end: float = 10.0, control_period: float = 0.0, dt: float = 1e-3,
        config: str | None = None) -> dict:
    from scvt_core.control import CASES, PAPER_INITIAL_ANGLE, ShiftControlLaw, settling_time, \
        simulate_shift
    from scvt_core.params import load_parameters
    p = load_parameters(config).scvt
    out = {}
    for case, gains in CASES.items():
        law = ShiftControlLaw(p, gains, lookahead=0.5 * control_period)
        r = simulate_shift(p, law, t_end, PAPER_INITIAL_ANGLE, 0.0, 1.0, 1.0, dt=dt,
                           control_period=control_period)
        out[case] = r
    out['open'] = simulate_shift(p, None, t_end, PAPER_INITIAL_ANGLE, 0.0, 1.0, 1.0, dt=dt)
    figures = {}
    for case in CASES:
        r = out[case]
        figures[case] = {
            'initial_error': float(r.error[0]),
            'peak_error': float(r.error[np.nanargmax(np.abs(r.error))]),
            'settle_1pct_of_peak': settling_time(r.t, r.error, 0.01, 'peak'),
            'settle_1pct_of_initial': settling_time(r.t, r.error, 0.01, 'initial'),
            # overshoot: the error crosses zero by more than 1 % of its peak
            'overshoot': bool(np.nanmax(-np.sign(r.error[np.nanargmax(np.abs(r.error))])
                                        * r.error) > 0.01 * np.nanmax(np.abs(r.error))),
            'shifting_force_min': float(np.nanmin(r.shifting_force)),
            'shifting_force_max': float(np.nanmax(r.shifting_force)),
            'saturated': bool(r.saturated.any()),
        }
    figures['open_loop_diverged_at'] = out['open'].diverged_at
    return {'runs': out, 'figures': figures}


def _save(fig, path: str) -> str:
    import matplotlib.pyplot as plt  # noqa: PLC0415
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot(res: dict, out_dir: str) -> list[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    os.makedirs(out_dir, exist_ok=True)
    runs = res['runs']
    a, b, op = runs['A'], runs['B'], runs['open']
    paths = []

    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    ax[0].plot(a.t, np.degrees(a.theta_d), 'k--', label=r'$\theta_d$')
    ax[0].plot(a.t, np.degrees(a.theta), label='case A')
    ax[0].plot(b.t, np.degrees(b.theta), ':', label='case B')
    ax[0].set_ylabel('variator angle [deg]')
    ax[0].set_title('Fig. 9 analogue: tracking, $F_i = F_o = 1$ N, $\\theta_0 = 42°$')
    ax[0].legend(loc='upper right')
    ok = np.isfinite(op.theta)
    ax[1].plot(op.t[ok], np.degrees(op.theta[ok]), 'r', label='open loop ($F_s = 0$)')
    ax[1].plot(a.t, np.degrees(a.theta_d), 'k--', label=r'$\theta_d$')
    ax[1].axhline(45.0, color='grey', lw=0.8, label=r'$\varphi$ = 45° (saddle)')
    ax[1].set_ylim(-95, 95)
    ax[1].set_xlabel('t [s]')
    ax[1].set_ylabel('variator angle [deg]')
    ax[1].legend(loc='lower right')
    paths.append(_save(fig, os.path.join(out_dir, 'fig9_shift_tracking.png')))

    fig, ax = plt.subplots(2, 1, figsize=(7, 6))
    m = a.t <= 1.2
    ax[0].plot(a.t[m], a.error[m], label='case A (k1=100, k2=20)')
    ax[0].plot(b.t[m], b.error[m], ':', label='case B (k1=50, k2=14.1)')
    ax[0].set_xlabel('t [s]')
    ax[0].set_ylabel(r'tracking error $e = \theta - \theta_d$ [rad]')
    ax[0].set_title('Fig. 10 analogue: (a) tracking error, (b) shifting force')
    ax[0].legend(loc='lower right')
    ax[1].plot(a.t, a.shifting_force, label='case A')
    ax[1].plot(b.t, b.shifting_force, ':', label='case B')
    ax[1].set_xlabel('t [s]')
    ax[1].set_ylabel(r'$F_s$ [N]')
    ax[1].legend(loc='upper right')
    paths.append(_save(fig, os.path.join(out_dir, 'fig10_error_control.png')))
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='plot_shift_tracking',
                                 description=__doc__.strip().split('\n')[0])
    ap.add_argument('out_dir', help='folder for the PNG files')
    ap.add_argument('--t-end', type=float, default=10.0)
    ap.add_argument('--control-period', type=float, default=0.0,
                    help='0: continuous-time law (paper); e.g. 0.001 for the 1 kHz loop')
    ap.add_argument('--config', default=None, help='parameter file (default config/mosts.yaml)')
    ap.add_argument('--json', action='store_true', help='print the figures as JSON')
    a = ap.parse_args(argv)
    if not (math.isfinite(a.t_end) and a.t_end > 0):
        ap.error('--t-end must be > 0')
    if not (math.isfinite(a.control_period) and a.control_period >= 0):
        ap.error('--control-period must be >= 0')
    try:
        res = run(a.t_end, a.control_period, config=a.config)
        paths = plot(res, a.out_dir)
    except (OSError, ValueError) as exc:
        print(f'plot_shift_tracking: {exc}', file=sys.stderr)
        return 1
    fig = res['figures']
    if a.json:
        print(json.dumps({'files': paths, **fig}, indent=2))
    else:
        for case in ('A', 'B'):
            f = fig[case]
            print(f"case {case}: e0 {f['initial_error']:.4f} rad, peak {f['peak_error']:.4f} rad, "
                  f"1% of peak after {f['settle_1pct_of_peak']:.3f} s, 1% of e0 after "
                  f"{f['settle_1pct_of_initial']:.3f} s, overshoot {f['overshoot']}, "
                  f"F_s {f['shifting_force_min']:.3f}..{f['shifting_force_max']:.3f} N")
        print(f"open loop leaves (-90, 90) deg at t = {fig['open_loop_diverged_at']:.3f} s")
        for p in paths:
            print('wrote', p)
    return 0


if __name__ == '__main__':
    sys.exit(main())

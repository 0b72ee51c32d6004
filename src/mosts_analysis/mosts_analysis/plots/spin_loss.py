"""
plot_spin_loss: the paper's Fig. 8 analogue, spin moments against the variator angle.

The spin moment of each kind of contact (input disc, output disc, variator; each twice
in the S-CVT) and their total over the six contacts, at a constant input speed
(3000 rpm in the paper), from :func:`scvt_core.spin_loss.sweep`, beside the paper's
band (total "almost 0.076 Nm", average 0.072 Nm)::

    plot_spin_loss [OUT.png] [--params FILE] [--input-speed-rpm 3000] [--form polar]
                   [--theta-max-deg 60] [--points 61] [--mu-kinetic MU]
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

__all__ = ['PAPER_BAND', 'spin_loss_figure', 'main']

# Fig. 8 of the paper: the total over the six contacts, average and maximum [Nm]
PAPER_BAND = (0.072, 0.076)


def spin_loss_figure(scvt_params, path: str, input_speed_rpm: float = 3000.0,
                     form: str = 'polar', theta_max_deg: float = 60.0,
                     points: int = 61) -> tuple[str, dict]:
    """Write the Fig. 8 analogue to ``path`` (PNG). Returns (path, the sweep)."""
    from scvt_core import spin_loss  # noqa: PLC0415
    import matplotlib  # noqa: PLC0415
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415

    w = input_speed_rpm * 2.0 * math.pi / 60.0
    thetas = np.radians(np.linspace(0.0, theta_max_deg, points))
    res = spin_loss.sweep(scvt_params, w, thetas, form)
    deg = np.degrees(thetas)
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.axhspan(*PAPER_BAND, color='0.85', lw=0,
               label=f'paper Fig. 8: total {PAPER_BAND[0]}-{PAPER_BAND[1]} Nm')
    # input disc and variator lie close together: told apart by the line style
    for k, name, style in zip(spin_loss.CONTACTS, ('input disc', 'output disc', 'variator'),
                              ('--', '-', ':')):
        ax.plot(deg, [2.0 * r[k] for r in res['rows']], style, lw=1.6, label=f'{name} (x2)')
    ax.plot(deg, [r['total'] for r in res['rows']], 'k', lw=2, label='total (6 contacts)')
    ax.set_xlabel('variator angle [deg]')
    ax.set_ylabel('spin moment [Nm]')
    ax.set_ylim(bottom=0.0)
    ax.set_title(f'Spin loss at {input_speed_rpm:.0f} rpm ({form}), cf. Fig. 8: '
                 f'max {res["total_max"]:.4f}, mean {res["total_mean"]:.4f} Nm', fontsize=9)
    ax.grid(True, alpha=0.4)
    ax.legend(fontsize=8, loc='upper right')
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path, res


def main(argv=None) -> int:
    from scvt_core.spin_loss import (add_sweep_arguments, summary_line,  # noqa: PLC0415
                                     sweep_parameters)
    ap = argparse.ArgumentParser(prog='plot_spin_loss', description=__doc__.strip().split('\n')[0])
    ap.add_argument('out', nargs='?', default='fig8_spin_loss.png', help='PNG file to write')
    add_sweep_arguments(ap)
    a = ap.parse_args(argv)
    try:
        path, res = spin_loss_figure(sweep_parameters(a), a.out, a.input_speed_rpm, a.form,
                                     a.theta_max_deg, a.points)
    except (ValueError, OSError) as exc:
        print(f'plot_spin_loss: {exc}', file=sys.stderr)
        return 2
    print(summary_line(res))
    print(f'wrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

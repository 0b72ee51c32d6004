"""
plot_plan: the planned path, wheel speeds and variator angle of a mission (PNG).

Analogues of the paper's Fig. 13(a) (designed path), Fig. 13(b) (wheel velocity
profile), Fig. 14 (variator angle trajectory) and Fig. 15(a) (motor speed), computed off
line by the same planning core the variator_planner node runs (no ROS needed)::

    plot_plan [mission.yaml] [--params config/mosts.yaml] [--out DIR] [--dt 0.001]

Default mission: config/missions/paper.yaml. Prints the plan summary and the figures
the paper quotes (motor speed range, theta_d range, distance, duration).
"""
from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np
from scvt_core.motor import rad_s_to_rpm
from scvt_core.params import load_parameters, ParameterError
from scvt_core.planning import default_missions_dir, load_mission, MissionError, plan_mission


def plan_figures(plan, out_dir: str) -> list:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    os.makedirs(out_dir, exist_ok=True)
    name = plan.mission.name
    t = plan.t
    v, _, _ = plan.wheel_arrays(t)
    piv = plan.pivot_mask(t)
    right = v
    left = np.where(piv, -v, v)
    files = []

    # Fig. 13(a): path
    ts, xs, ys, yaws = plan.path(3000)
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    ax.plot(xs, ys, 'k-', lw=1.5)
    for seg in plan.segments:
        if seg.type == 'pivot':
            s = plan.sample(seg.t_start, prediction=False)
            ax.plot(s.x, s.y, 'o', color='tab:red')
            ax.annotate(f'{math.degrees(seg.heading_change):+.0f}°', (s.x, s.y),
                        textcoords='offset points', xytext=(6, 6))
    ax.plot(xs[0], ys[0], 's', color='tab:green', label='start')
    ax.plot(xs[-1], ys[-1], '^', color='tab:blue', label='end')
    ax.set_aspect('equal', 'datalim')
    title = f'{name}: planned path ({plan.total_distance:.2f} m, {plan.duration:.2f} s)'
    files.append(_finish(fig, ax, out_dir, f'{name}_path.png', 'x [m]', 'y [m]', title,
                         legend=True))

    # Fig. 13(b): wheel speeds
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, rad_s_to_rpm(left), label='left wheel')
    ax.plot(t, rad_s_to_rpm(right), '--', label='right wheel')
    _shade(ax, plan)
    files.append(_finish(fig, ax, out_dir, f'{name}_wheel_speed.png', 'time [s]',
                         'wheel speed [rpm]', f'{name}: wheel speed profile (sine ramps)',
                         legend=True))

    # Fig. 14: variator angle
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, np.degrees(plan.theta_d), 'k-')
    _shade(ax, plan)
    files.append(_finish(fig, ax, out_dir, f'{name}_variator_angle.png', 'time [s]',
                         'variator angle θ_d [deg]',
                         f'{name}: variator angle trajectory (computed torque, 12 V)'))

    # Fig. 15(a): motor speed
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, rad_s_to_rpm(plan.motor_speed), 'k-')
    _shade(ax, plan)
    files.append(_finish(fig, ax, out_dir, f'{name}_motor_speed.png', 'time [s]',
                         'motor speed [rpm]', f'{name}: predicted motor speed'))
    return files


def _shade(ax, plan):
    for seg in plan.segments:
        if seg.type.startswith('switch'):
            ax.axvspan(seg.t_start, seg.t_end, color='0.9', lw=0)


def _finish(fig, ax, out_dir, name, xlabel, ylabel, title, legend=False):
    """Label and grid ``ax``, then save ``fig`` as ``name`` in ``out_dir``; the path."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend()
    return _save(fig, out_dir, name)


def _save(fig, out_dir, name):
    path = os.path.join(out_dir, name)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    import matplotlib.pyplot as plt
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='plot_plan', description=__doc__.strip().split('\n')[0])
    ap.add_argument('mission', nargs='?',
                    default=os.path.join(default_missions_dir(), 'paper.yaml'))
    ap.add_argument('--params', default=None, help='parameter file (default config/mosts.yaml)')
    ap.add_argument('--out', default='plots', help='output directory (default ./plots)')
    ap.add_argument('--dt', type=float, default=1e-3, help='prediction step [s]')
    a = ap.parse_args(argv)
    if not (math.isfinite(a.dt) and 1e-5 <= a.dt <= 0.1):
        print('plot_plan: --dt must be within [1e-5, 0.1] s', file=sys.stderr)
        return 2
    try:
        params = load_parameters(a.params)
        plan = plan_mission(load_mission(a.mission), params, dt=a.dt)
    except (MissionError, ParameterError) as exc:
        print(f'plot_plan: {exc}', file=sys.stderr)
        return 1
    print(plan.summary())
    rpm = rad_s_to_rpm(plan.motor_speed)
    print(f'motor speed {rpm.min():.0f}..{rpm.max():.0f} rpm (paper: 6500..7000 rpm); '
          f'theta_d {math.degrees(plan.theta_d.min()):.2f}..'
          f'{math.degrees(plan.theta_d.max()):.2f} deg (paper Fig. 14: about -2..8 deg)')
    for f in plan_figures(plan, a.out):
        print(f'wrote {f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

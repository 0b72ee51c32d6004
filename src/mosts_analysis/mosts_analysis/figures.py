"""
PNG figures of a recorded run in the form of the paper's figures (matplotlib Agg).

Pure Python, no rclpy. Every figure is written for any bag; where the bag lacks what a
figure shows, the figure says so instead of being left out:

    fig13a_path.png               path (odom), cf. Fig. 13(a)
    fig13b_wheel_speeds.png       wheel speeds, cf. Fig. 13(b)
    fig14_variator_angle.png      variator angle, cf. Fig. 14
    fig15_motor_speed_torque.png  motor speed and torque K_t i_a, cf. Fig. 15
    fig16_motor_current.png       motor current, cf. Fig. 16
    power_per_segment.png         |e_a i_a| over time, energy per segment
    table3_energy.png             Table 3: the paper's figures beside this run's
    energy_terms.png              each mission's energy terms, stacked
    fig8_spin_loss.png            spin moments at 3000 rpm, cf. Fig. 8 (the parameters)

Mission windows are drawn as dashed lines, segments shaded.
"""
from __future__ import annotations

import os

import numpy as np

__all__ = ['write_figures', 'FIGURES']

FIGURES = ('fig13a_path.png', 'fig13b_wheel_speeds.png', 'fig14_variator_angle.png',
           'fig15_motor_speed_torque.png', 'fig16_motor_current.png', 'power_per_segment.png',
           'table3_energy.png', 'energy_terms.png', 'fig8_spin_loss.png')
_COLORS = ['#dde8f5', '#f5e6dd', '#e2f5dd', '#f2ddf5', '#f5f3dd', '#ddf5f3']
_TERM_COLORS = {'load': '#4c72b0', 'copper': '#dd8452', 'spin': '#55a868',
                'friction': '#c44e52', 'flywheel': '#8172b3'}


def _time_axes(ax, account):
    for k, s in enumerate(account['segments']):
        ax.axvspan(s['t_start'], s['t_end'], color=_COLORS[k % len(_COLORS)], lw=0, zorder=0)
    if not account['whole_bag']:
        for m in account['missions']:
            for x in (m['t_start'], m['t_end']):
                ax.axvline(x, color='0.3', ls='--', lw=0.8, zorder=1)
    ax.set_xlabel('t [s]')
    ax.grid(True, alpha=0.4)


def _missing(ax, what):
    ax.text(0.5, 0.5, f'not in this bag: {what}', ha='center', va='center',
            transform=ax.transAxes, color='0.4')
    ax.set_xticks([])
    ax.set_yticks([])


def _table3(ax, account):
    p = account['paper_table3']
    base = account['baseline']
    labels = ['paper\nMOSTS sim', 'paper\nMOSTS exp', 'paper\ndiff. drive']
    values = [p['mosts_simulation'], p['mosts_experiment'], p['diffdrive_simulation']]
    colors = ['0.65', '0.65', '0.45']
    labels += ['this run\nMOSTS', 'this run\ndiff. drive']
    values += [account['mission_energy'], base['energy'] if base.get('available') else 0.0]
    colors += ['#4c72b0', '#c44e52']
    x = np.arange(len(values))
    ax.bar(x, values, color=colors)
    extra = account['mission_energy_at_start_speed'] - account['mission_energy']
    if np.isfinite(extra) and extra > 0:
        ax.bar([3], [extra], bottom=[account['mission_energy']], color='none',
               edgecolor='#4c72b0', hatch='//', label='flywheel recharge (counted back)')
        ax.legend(fontsize=8, loc='upper left')
    for k, v in enumerate(values):
        ax.text(k, v, f'{v:.0f}' if v else 'n/a', ha='center', va='bottom', fontsize=8)
    ax.set_xticks(x)
    ax.set_xticklabels(labels, fontsize=8)
    ax.set_ylabel('energy [J]')
    ax.set_title('Table 3: energy consumption, MOSTS against the differential drive '
                 "(this run: the missions' windows)", fontsize=9)
    ax.grid(True, axis='y', alpha=0.4)


def _terms(ax, account):
    rows = account['missions']
    x = np.arange(len(rows))
    pos = np.zeros(len(rows))
    neg = np.zeros(len(rows))
    for name, color in _TERM_COLORS.items():
        v = np.array([r['terms'][name] for r in rows], float)
        v = np.where(np.isfinite(v), v, 0.0)
        bottom = np.where(v >= 0, pos, neg)
        estimate = name in rows[0]['estimates']
        ax.bar(x, v, bottom=bottom, color=color, width=0.5, alpha=0.55 if estimate else 1.0,
               hatch='..' if estimate else None,
               label=name + (' (model estimate)' if estimate else ''))
        pos += np.where(v >= 0, v, 0.0)
        neg += np.where(v < 0, v, 0.0)
    raw = [r['energy'] for r in rows]
    ax.hlines(raw, x - 0.35, x + 0.35, colors='k', lw=2.5, label='raw ∫|e i| dt')
    for k, v in enumerate(raw):
        ax.text(k + 0.37, v, f'{v:.0f} J', va='center', fontsize=8)
    ax.axhline(0.0, color='k', lw=0.8)
    ax.set_xlim(-0.75, len(rows) - 0.25)
    ax.set_xticks(x)
    ax.set_xticklabels([f"{r['number']}: {r['name'] or 'whole bag'}" for r in rows], fontsize=8)
    ax.set_ylabel('energy [J]')
    ax.set_title('Energy terms of each mission', fontsize=9)
    ax.legend(fontsize=7, loc='upper left', bbox_to_anchor=(1.02, 1.0))
    ax.grid(True, axis='y', alpha=0.4)


def write_figures(run, account, params, outdir: str) -> list:
    """Write :data:`FIGURES` into ``outdir``; returns their paths."""
    import matplotlib  # noqa: PLC0415
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415
    from .plots.spin_loss import spin_loss_figure  # noqa: PLC0415

    os.makedirs(outdir, exist_ok=True)
    written = []

    def save(fig, name):
        path = os.path.join(outdir, name)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    fig, ax = plt.subplots(figsize=(5, 5))
    if run.odom_x is not None and len(run.odom_x):
        ax.plot(run.odom_x, run.odom_y, 'k-')
        ax.set_aspect('equal', adjustable='datalim')
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.grid(True)
    else:
        _missing(ax, 'odom')
    ax.set_title('Path (odom), cf. Fig. 13(a)')
    save(fig, FIGURES[0])

    fig, ax = plt.subplots(figsize=(7, 3.5))
    if run.wheel_t is not None:
        _time_axes(ax, account)
        ax.plot(run.wheel_t, run.wheel_left, label='left')
        ax.plot(run.wheel_t, run.wheel_right, '--', label='right')
        ax.set_ylabel('wheel speed [rad/s]')
        ax.legend()
    else:
        _missing(ax, 'wheel speeds (scvt/state, joint_states)')
    ax.set_title('Wheel speeds, cf. Fig. 13(b)')
    save(fig, FIGURES[1])

    fig, ax = plt.subplots(figsize=(7, 3.5))
    if run.variator_angle is not None:
        _time_axes(ax, account)
        ax.plot(run.scvt_t, np.degrees(run.variator_angle))
        ax.set_ylabel('variator angle [deg]')
    else:
        _missing(ax, 'scvt/state')
    ax.set_title('Variator angle, cf. Fig. 14')
    save(fig, FIGURES[2])

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for a in (a1, a2):
        _time_axes(a, account)
    a1.plot(run.motor_t, run.motor_speed * 60.0 / (2 * np.pi))
    a1.set_ylabel('motor speed [rpm]')
    a1.set_title('Motor speed and torque, cf. Fig. 15')
    a2.plot(run.motor_t, params.motor.torque_constant * run.current)
    a2.set_ylabel('motor torque K_t i_a [Nm]')
    save(fig, FIGURES[3])

    fig, ax = plt.subplots(figsize=(7, 3.5))
    _time_axes(ax, account)
    ax.plot(run.motor_t, run.current)
    ax.set_ylabel('armature current [A]')
    ax.set_title('Motor current, cf. Fig. 16')
    save(fig, FIGURES[4])

    fig, ax = plt.subplots(figsize=(7, 3.5))
    _time_axes(ax, account)
    ax.plot(run.motor_t, np.abs(run.voltage * run.current), 'k-', lw=0.8)
    top = ax.get_ylim()[1]
    for s in account['segments']:
        ax.text(0.5 * (s['t_start'] + s['t_end']), top * 0.92,
                f"{s['type']}\n{s['energy']:.0f} J", ha='center', va='top', fontsize=6)
    ax.set_ylabel('|e_a i_a| [W]')
    ax.set_title(f"Power per segment: bag {account['energy']:.1f} J, missions "
                 f"{account['mission_energy']:.1f} J")
    save(fig, FIGURES[5])

    fig, ax = plt.subplots(figsize=(7, 4))
    _table3(ax, account)
    save(fig, FIGURES[6])

    fig, ax = plt.subplots(figsize=(1.5 * len(account['missions']) + 5.5, 4))
    _terms(ax, account)
    save(fig, FIGURES[7])

    path = os.path.join(outdir, FIGURES[8])
    spin_loss_figure(params.scvt, path)
    written.append(path)
    return written

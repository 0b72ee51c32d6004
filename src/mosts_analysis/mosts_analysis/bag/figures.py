"""PNG figures of a recorded run in the form of the paper's Figs. 13-16 (matplotlib Agg).

Pure Python, no rclpy. Figures: path (13a), wheel speeds (13b), variator angle (14),
motor speed and torque (15), motor current (16), power over time per segment.
"""
from __future__ import annotations

import os

import numpy as np

__all__ = ['write_figures']

_COLORS = ['#dde8f5', '#f5e6dd', '#e2f5dd', '#f2ddf5', '#f5f3dd', '#ddf5f3']


def _shade(ax, account):
    for k, s in enumerate(account['segments']):
        ax.axvspan(s['t_start'], s['t_end'], color=_COLORS[k % len(_COLORS)], lw=0, zorder=0)


def write_figures(run, account, params, outdir: str) -> list:
    import matplotlib  # noqa: PLC0415
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt  # noqa: PLC0415

    os.makedirs(outdir, exist_ok=True)
    written = []

    def save(fig, name):
        path = os.path.join(outdir, name)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)

    if run.odom_x is not None:
        fig, ax = plt.subplots(figsize=(5, 5))
        ax.plot(run.odom_x, run.odom_y, 'k-')
        ax.set_aspect('equal', adjustable='datalim')
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.set_title('Path (odom), cf. Fig. 13(a)')
        ax.grid(True)
        save(fig, 'fig13a_path.png')
    if run.wheel_t is not None:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        _shade(ax, account)
        ax.plot(run.wheel_t, run.wheel_left, label='left')
        ax.plot(run.wheel_t, run.wheel_right, '--', label='right')
        ax.set_xlabel('t [s]')
        ax.set_ylabel('wheel speed [rad/s]')
        ax.set_title('Wheel speeds, cf. Fig. 13(b)')
        ax.legend()
        ax.grid(True)
        save(fig, 'fig13b_wheel_speeds.png')
    if run.variator_angle is not None:
        fig, ax = plt.subplots(figsize=(7, 3.5))
        _shade(ax, account)
        ax.plot(run.scvt_t, np.degrees(run.variator_angle))
        ax.set_xlabel('t [s]')
        ax.set_ylabel('variator angle [deg]')
        ax.set_title('Variator angle, cf. Fig. 14')
        ax.grid(True)
        save(fig, 'fig14_variator_angle.png')
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    _shade(a1, account)
    _shade(a2, account)
    a1.plot(run.motor_t, run.motor_speed * 60.0 / (2 * np.pi))
    a1.set_ylabel('motor speed [rpm]')
    a1.set_title('Motor speed and torque, cf. Fig. 15')
    a2.plot(run.motor_t, params.motor.torque_constant * run.current)
    a2.set_ylabel('motor torque K_t i_a [Nm]')
    a2.set_xlabel('t [s]')
    a1.grid(True)
    a2.grid(True)
    save(fig, 'fig15_motor_speed_torque.png')
    fig, ax = plt.subplots(figsize=(7, 3.5))
    _shade(ax, account)
    ax.plot(run.motor_t, run.current)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('armature current [A]')
    ax.set_title('Motor current, cf. Fig. 16')
    ax.grid(True)
    save(fig, 'fig16_motor_current.png')
    fig, ax = plt.subplots(figsize=(7, 3.5))
    _shade(ax, account)
    ax.plot(run.motor_t, np.abs(run.voltage * run.current), 'k-', lw=0.8)
    for s in account['segments']:
        ax.text(0.5 * (s['t_start'] + s['t_end']), ax.get_ylim()[1] * 0.92,
                f"{s['type']}\n{s['energy']:.0f} J", ha='center', va='top', fontsize=7)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('|e_a i_a| [W]')
    ax.set_title(f"Power per segment, E = {account['energy']:.1f} J")
    ax.grid(True)
    save(fig, 'power_per_segment.png')
    return written

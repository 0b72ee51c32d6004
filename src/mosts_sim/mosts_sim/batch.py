"""Batch mode: a mission through planner + shift control law + plant, in one process, no ROS.

The same cores as the node graph: :func:`scvt_core.planner.plan_mission` (wheel-speed
profile), :class:`scvt_core.planner.MotorSpeedPredictor` and
:func:`scvt_core.planner.variator_reference` (computed-torque variator reference,
re-planned every step on the MEASURED motor speed, as the variator_planner node does),
:class:`scvt_core.control.ShiftControlLaw` (eq. 23-28, case A) with the plant's contact
forces, and :class:`scvt_core.plant.Plant` (RK4, 1 ms). Pivot segments drive the pivot
switch like the pivot sequencer (to pivot / to drive during the switch periods, variator
regulated at neutral). Energy: :func:`scvt_core.energy.integrate_energy` of the plant's
armature voltage and current; the differential-drive baseline
(:class:`scvt_core.diffdrive.DiffDriveBaseline`) follows the same wheel-speed plan.

    batch_mission [--mission config/missions/paper.yaml] [--losses] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time as _time
from dataclasses import dataclass, field

import numpy as np

from scvt_core import planner as _planner
from scvt_core.control import ShiftControlLaw, advance_reference
from scvt_core.diffdrive import DiffDriveBaseline
from scvt_core.energy import integrate_energy
from scvt_core.mission import MissionError, default_missions_dir
from scvt_core.params import MostsParams, ParameterError, load_parameters

from scvt_core.plant import (DIRECTION_OFF, DIRECTION_TO_DRIVE, DIRECTION_TO_PIVOT, MODE_FORCE,
                    Plant, PlantOptions)

__all__ = ['BatchResult', 'run_mission', 'main', 'PAPER_FIGURES']

RPM = 60.0 / (2.0 * math.pi)
# the variator_planner node's rate (config/variator_planner.yaml `rate`)
REFERENCE_RATE = 250.0
# Table 3 of the paper [J]
PAPER_FIGURES = {'mosts_sim': 727.86, 'mosts_experiment': 1294.92, 'diffdrive_sim': 1389.61}


@dataclass
class BatchResult:
    mission: str
    losses: bool
    duration: float
    steps: int
    wall_time: float
    energy: float                       # MOSTS, integral |e i| dt [J]
    diffdrive_energy: float
    ratio: float                        # MOSTS / differential drive
    motor_speed_min_rpm: float
    motor_speed_max_rpm: float
    peak_current: float                 # MOSTS [A]
    start_current_peak: float           # MOSTS, first 0.5 s [A]
    diffdrive_peak_current: float
    diffdrive_start_current_peak: float
    diffdrive_saturated: int
    diffdrive_vehicle_inertia: bool
    diffdrive_energy_other: float       # the other diff-drive model (see run_mission)
    diffdrive_peak_current_other: float
    final_pose: tuple                   # (x, y, yaw) of the plant
    planned_pose: tuple
    distance: float                     # plant odometry path length [m]
    max_tracking_error: float           # |theta - theta_d| while tracking [rad]
    variator_angle_range_deg: tuple
    slip_steps: int
    energy_terms: dict = field(default_factory=dict)
    traces: dict = field(default_factory=dict, repr=False)

    @property
    def realtime_factor(self) -> float:
        return self.duration / self.wall_time if self.wall_time > 0 else math.inf

    def as_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != 'traces'}
        d['realtime_factor'] = self.realtime_factor
        d['paper'] = PAPER_FIGURES
        return d


def _default_mission() -> str:
    return os.path.join(default_missions_dir(), 'paper.yaml')


def run_mission(mission=None, params: MostsParams | None = None, losses: bool = False,
                options: PlantOptions | None = None, keep_traces: bool = False,
                case: str = 'A', diffdrive_vehicle_inertia: bool = False,
                reference_rate: float | None = REFERENCE_RATE) -> BatchResult:
    """Run a mission (path, YAML text or Mission) through plan + control + plant.

    The variator reference is re-planned at ``reference_rate`` [Hz] (the variator_planner
    node's rate, 250 Hz; None: every plant step) and moved along its derivatives in
    between (:func:`scvt_core.control.advance_reference`), as the shift controller
    does with the planner's messages.

    The differential drive is evaluated twice: as the paper models it (its load is the
    2.5215 Nm load torque and the motor inertia; ``diffdrive_vehicle_inertia=False``,
    the headline figure) and with the 50 kg vehicle's inertia at its wheels as well
    (``diffdrive_energy_other``). MOSTS always carries the vehicle's inertia (reflected
    through the S-CVT ratio it costs little).
    """
    params = params or load_parameters()
    mission = _default_mission() if mission is None else mission
    plan = _planner.plan_mission(mission, params, predict=False)
    if options is None:
        options = PlantOptions(losses=losses)
    plant = Plant(params, options)
    dt = options.step
    pred = _planner.MotorSpeedPredictor(params, friction=options.losses and options.bearing_friction)
    law = ShiftControlLaw(params.scvt, case=case)
    n = int(math.ceil(plan.duration / dt - 1e-9))
    s = plant.state
    # traces as lists (a list append costs less than a numpy item store), arrays at the end.
    # Time and voltage are not recorded per step: the plant's clock advances by exactly
    # dt each step (s.t += dt, rebuilt below by the same additions in the same order) and
    # the supply voltage is held (the batch never changes it); both checked at the end.
    t0, v0 = s.t, s.armature_voltage
    I, W, TH = [s.armature_current], [s.motor_speed], [s.variator_angle]
    max_err = 0.0
    slip_steps = 0
    dist = 0.0
    segs = plan.segments
    # per segment, once: (switch threshold, pivot command, tracking, mode)
    pivot_cmd = {'switch_to_pivot': DIRECTION_TO_PIVOT, 'switch_to_drive': DIRECTION_TO_DRIVE}
    seg_info = [(sg.t_end - 1e-12, pivot_cmd.get(sg.type, DIRECTION_OFF), sg.profile is not None,
                 sg.mode) for sg in segs]
    last_seg = len(segs) - 1
    seg_i = 0
    t_next, direction, tracking, mode = seg_info[seg_i]
    every = 1 if not reference_rate else max(1, int(round(1.0 / (reference_rate * dt))))
    ref_k, ref = -every, (0.0, 0.0, 0.0)
    advance = advance_reference
    wall0 = _time.perf_counter()
    grid = np.arange(n + 1) * dt
    WS, WA, WJ = (a.tolist() for a in plan.wheel_arrays(grid))
    # bound once: the loop runs ~22000 times per mission
    predict, reference, compute = pred.predict, _planner.variator_reference, law.compute
    set_pivot, set_shift, step = plant.set_pivot_command, plant.set_shift_command, plant.step
    hypot = math.hypot
    i_app, w_app, th_app = I.append, W.append, TH.append
    for k in range(n):
        t = s.t
        if t >= t_next and seg_i < last_seg:
            while seg_i < last_seg and t >= t_next:
                seg_i += 1
                t_next, direction, tracking, mode = seg_info[seg_i]
            ref_k = -every          # a new segment re-plans at once
            if not direction:
                set_pivot(DIRECTION_OFF)    # once, at the segment's start: a switch ended
        if direction:
            set_pivot(direction)    # every step of a switch: the plant's pivot watchdog wants it
        # (outside a switch the command is DIRECTION_OFF: the plant keeps it, and its
        # watchdog only ever falls back to it, so repeating it every step changes nothing)
        th = s.variator_angle
        if tracking:
            if k - ref_k >= every:
                ws, wa, wj = WS[k], WA[k], WJ[k]
                wm = s.motor_speed
                _, dwm, ddwm = predict(wm, (ws, wa, wj), mode)
                ref = reference(ws, wa, wm, dwm, params, wj, ddwm)  # with the jerks
                ref_k = k
            if k == ref_k:
                th_d, thd_d, thdd_d = ref
            else:
                thdd_d = ref[2]
                th_d, thd_d = advance(ref[0], ref[1], thdd_d, (k - ref_k) * dt)
        else:
            th_d, thd_d, thdd_d = 0.0, 0.0, 0.0
        out = compute(th, s.variator_velocity, s.input_force, s.output_force,
                      th_d, thd_d, thdd_d)
        set_shift(MODE_FORCE, out[0])              # out.shifting_force
        if tracking:
            err = abs(th - th_d)
            if err > max_err:
                max_err = err
        xa, ya = s.x, s.y
        step()
        dist += hypot(s.x - xa, s.y - ya)
        if s.slip:
            slip_steps += 1
        i_app(s.armature_current)
        w_app(s.motor_speed)
        th_app(s.variator_angle)
    wall = _time.perf_counter() - wall0
    # (np.add.accumulate adds in sequence, as the plant's clock did: the same floats)
    T = np.add.accumulate(np.concatenate(([t0], np.full(n, dt))))
    V = np.full(n + 1, v0)
    if T[-1] != s.t or s.armature_voltage != v0:
        raise RuntimeError('batch: the plant clock or its voltage did not follow the batch '
                           f'(t {s.t!r} vs {T[-1]!r}, voltage {s.armature_voltage!r} vs {v0!r})')
    I, W, TH = (np.array(a, dtype=float) for a in (I, W, TH))
    energy = integrate_energy(T, V, I, max_gap=1.5 * dt).energy
    # differential drive on the same wheel-speed plan
    tt = T
    ws_ref = plan.wheel_arrays(tt)[0]
    piv = plan.pivot_mask(tt)
    wl = np.where(piv, -ws_ref, ws_ref)
    dd_kw = dict(friction=options.losses and options.bearing_friction,
                 load_model=options.load_model)
    dd = DiffDriveBaseline(params, vehicle_inertia=diffdrive_vehicle_inertia,
                           **dd_kw).simulate(tt, wl, ws_ref)
    dd_other = DiffDriveBaseline(params, vehicle_inertia=not diffdrive_vehicle_inertia,
                                 **dd_kw).simulate(tt, wl, ws_ref)
    early = T <= 0.5
    end = plan.sample(plan.duration, prediction=False)
    res = BatchResult(
        mission=plan.mission.name, losses=options.losses, duration=float(T[-1]), steps=n,
        wall_time=wall, energy=energy, diffdrive_energy=dd.energy,
        ratio=energy / dd.energy if dd.energy > 0 else math.nan,
        motor_speed_min_rpm=float(W.min() * RPM), motor_speed_max_rpm=float(W.max() * RPM),
        peak_current=float(np.max(np.abs(I))),
        start_current_peak=float(np.max(np.abs(I[early]))),
        diffdrive_peak_current=dd.peak_current,
        diffdrive_start_current_peak=float(np.max(np.abs(dd.current[:, early]))),
        diffdrive_saturated=dd.saturated,
        diffdrive_vehicle_inertia=diffdrive_vehicle_inertia,
        diffdrive_energy_other=dd_other.energy,
        diffdrive_peak_current_other=dd_other.peak_current,
        final_pose=(s.x, s.y, s.yaw), planned_pose=(end.x, end.y, end.yaw),
        distance=dist, max_tracking_error=max_err,
        variator_angle_range_deg=(float(np.degrees(TH.min())), float(np.degrees(TH.max()))),
        slip_steps=int(slip_steps), energy_terms=plant.energy_balance())
    if keep_traces:
        res.traces = {'t': T, 'voltage': V, 'current': I, 'motor_speed': W, 'theta': TH,
                      'diffdrive_current': dd.current, 'diffdrive_voltage': dd.voltage}
    return res


def _format(r: BatchResult) -> str:
    pf = PAPER_FIGURES
    lines = [
        f"mission '{r.mission}', losses {'on' if r.losses else 'off (ideal)'}: "
        f'{r.duration:.3f} s simulated in {r.wall_time:.2f} s ({r.realtime_factor:.0f}x real time)',
        f'  MOSTS energy          {r.energy:9.2f} J   (paper sim {pf["mosts_sim"]} J, '
        f'experiment {pf["mosts_experiment"]} J)',
        f'  differential drive    {r.diffdrive_energy:9.2f} J   (paper {pf["diffdrive_sim"]} J; '
        f'{"with" if r.diffdrive_vehicle_inertia else "without"} vehicle inertia; '
        f'{"without" if r.diffdrive_vehicle_inertia else "with"} it: {r.diffdrive_energy_other:.2f} J, '
        f'peak {r.diffdrive_peak_current_other:.1f} A)',
        f'  ratio MOSTS/diff      {r.ratio:9.3f}     (paper {pf["mosts_sim"] / pf["diffdrive_sim"]:.3f})',
        f'  motor speed           {r.motor_speed_min_rpm:.0f} .. {r.motor_speed_max_rpm:.0f} rpm '
        '(paper 6500..7000)',
        f'  current peak          MOSTS {r.peak_current:.2f} A (start {r.start_current_peak:.2f} A), '
        f'diff drive {r.diffdrive_peak_current:.2f} A (start {r.diffdrive_start_current_peak:.2f} A)',
        f'  variator angle        {r.variator_angle_range_deg[0]:.2f} .. '
        f'{r.variator_angle_range_deg[1]:.2f} deg, max tracking error '
        f'{math.degrees(r.max_tracking_error):.3f} deg, slip steps {r.slip_steps}',
        f'  final pose            x {r.final_pose[0]:.3f} m, y {r.final_pose[1]:.3f} m, yaw '
        f'{math.degrees(r.final_pose[2]):.2f} deg (plan {r.planned_pose[0]:.3f}, '
        f'{r.planned_pose[1]:.3f}, {math.degrees(r.planned_pose[2]):.2f} deg); path {r.distance:.3f} m',
        '  energy terms [J]      ' + ', '.join(f'{k} {v:.2f}' for k, v in r.energy_terms.items()),
    ]
    if r.diffdrive_saturated:
        lines.append(f'  WARNING: the differential drive needed more than the supply voltage '
                     f'in {r.diffdrive_saturated} samples')
    return '\n'.join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='batch_mission', description=__doc__.split('\n')[0])
    ap.add_argument('--mission', default=None, help='mission YAML (default config/missions/paper.yaml)')
    ap.add_argument('--params', default=None, help='parameter file (default config/mosts.yaml)')
    ap.add_argument('--losses', action='store_true', help='spin loss + bearing friction on')
    ap.add_argument('--no-spin-loss', action='store_true', help='with --losses: no spin loss')
    ap.add_argument('--no-friction', action='store_true', help='with --losses: no bearing friction')
    ap.add_argument('--no-slip', action='store_true', help='no traction limit')
    ap.add_argument('--force-model', choices=('contact', 'paper'), default='contact',
                    help='F_i, F_o of eq. 3 in the plant (see scvt_core.plant)')
    ap.add_argument('--step', type=float, default=1e-3, help='RK4 step [s]')
    ap.add_argument('--case', choices=('A', 'B'), default='A')
    ap.add_argument('--diffdrive-vehicle-inertia', action='store_true',
                    help='headline differential-drive figure with the vehicle inertia')
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)
    try:
        params = load_parameters(a.params)
        opts = PlantOptions(step=a.step, losses=a.losses, spin_loss=not a.no_spin_loss,
                            bearing_friction=not a.no_friction, traction_limit=not a.no_slip,
                            force_model=a.force_model)
        r = run_mission(a.mission, params, options=opts, case=a.case,
                        diffdrive_vehicle_inertia=a.diffdrive_vehicle_inertia)
    except (MissionError, ParameterError, ValueError, OSError) as exc:
        print(f'batch_mission: {exc}', file=sys.stderr)
        return 2
    try:
        if a.json:
            print(json.dumps(r.as_dict(), indent=1, default=float))
        else:
            print(_format(r))
    except BrokenPipeError:          # e.g. piped into `head`
        sys.stderr.close()
    return 0


if __name__ == '__main__':
    sys.exit(main())

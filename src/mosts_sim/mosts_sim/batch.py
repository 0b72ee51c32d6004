"""
Batch mode: a mission through runner, sequencer, shift law and plant, no ROS.

The mission runner, the pivot sequencer, the shift control law and the plant step in lockstep
in one process.

The same cores as the node graph: :func:`scvt_core.planning.plan_mission` (wheel-speed
profile), :class:`scvt_core.planning.MissionRunner` (the variator reference re-planned on
the MEASURED motor speed, the wheel rotation fed back on the plan, the switch handshake;
:class:`~scvt_core.planning.RunnerConfig` as deployed),
:class:`scvt_core.sequencer.PivotSequencer` (the runner's switch requests go to it, its
direction to the plant's pivot switch, its state and its results back to the runner),
:class:`scvt_core.control.ShiftLoop` (the shift controller's step: eqs. 23-28, case A, its
supervisor and delay compensation) with the plant's contact forces, and
:class:`scvt_core.plant.Plant` (RK4, 1 ms). The runner and the sequencer step
at ``reference_rate``, the law at ``control_rate`` (its force held in between, the
reference moved along its derivatives); a command computed from the state at t is applied
from t + ``command_delay``. Energy: :func:`scvt_core.energy.integrate_energy` of the
plant's armature voltage and current; the differential-drive baseline
(:class:`scvt_core.diffdrive.DiffDriveBaseline`) follows the same wheel-speed plan.

    batch_mission [--mission config/missions/paper.yaml] [--losses] [--json]
"""
from __future__ import annotations

import argparse
from collections import deque
from dataclasses import dataclass, field
import json
import math
import os
import sys
import time as _time
from typing import Callable, Optional

import numpy as np

from scvt_core.control import CASES, LoopConfig, ShiftLoop
from scvt_core.control.loop import REFERENCE_REGULATE, REFERENCE_TRACK
from scvt_core.diffdrive import DiffDriveBaseline
from scvt_core.energy import flywheel_recharge, integrate_energy
from scvt_core.interfaces import CONTROL_RATE, REFERENCE_RATE
from scvt_core.params import load_parameters, MostsParams, ParameterError
from scvt_core.planning import (default_missions_dir, Fault, MissionError, MissionResult,
                                MissionRunner, MotorSpeedPredictor, plan_mission, RunnerConfig,
                                RunnerOutput)
from scvt_core.plant import FORCE_MODELS, MODE_FORCE, MODE_HOLD, Plant, PlantOptions
from scvt_core.sequencer import PivotSequencer, SequencerConfig, SwitchFeedback

__all__ = ['BatchResult', 'run_mission', 'main', 'PAPER_FIGURES']

# the force estimate that reads F_i, F_o as the plant's force model does
# (config/shift_controller.yaml, estimator.method)
_ESTIMATOR = {'paper': 'given', 'contact': 'kinematic'}

RPM = 60.0 / (2.0 * math.pi)
# Table 3 of the paper [J]
PAPER_FIGURES = {'mosts_sim': 727.86, 'mosts_experiment': 1294.92, 'diffdrive_sim': 1389.61}
# simulated time a mission may take beyond its plan before the batch gives up [s]
OVERTIME = 60.0
_SHIFT, _PIVOT = 0, 1


@dataclass
class BatchResult:
    mission: str
    losses: bool
    duration: float                     # simulated, until the runner finished [s]
    planned_duration: float             # the plan's [s]
    steps: int
    wall_time: float
    result: Optional[MissionResult]     # None: not finished within OVERTIME
    fault: Optional[Fault]
    message: str
    energy: float                       # MOSTS, integral |e i| dt [J] (raw)
    flywheel_recharge: float            # to bring the motor back to its start speed [J]
    diffdrive_energy: float
    ratio: float                        # MOSTS counted back / differential drive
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
    max_tracking_error: float           # |theta - theta_d| at the law's steps, tracking [rad]
    variator_angle_range_deg: tuple
    slip_steps: int
    control_rate: float                 # [Hz]
    reference_rate: Optional[float]     # [Hz]; None: every plant step
    command_delay: float                # [s]
    switch_attempts: int                # switch requests, repeats included
    energy_terms: dict = field(default_factory=dict)
    traces: dict = field(default_factory=dict, repr=False)

    @property
    def realtime_factor(self) -> float:
        return self.duration / self.wall_time if self.wall_time > 0 else math.inf

    @property
    def pose_error(self) -> float:
        """Distance of the final pose from the planned one [m]."""
        return math.hypot(self.final_pose[0] - self.planned_pose[0],
                          self.final_pose[1] - self.planned_pose[1])

    @property
    def energy_counted_back(self) -> float:
        """
        Return the energy of MOSTS counted back to its starting motor speed [J].

        Raw + the flywheel's recharge: the figure Table 3's simulation gives.
        """
        return self.energy + self.flywheel_recharge

    def as_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != 'traces'}
        d['realtime_factor'] = self.realtime_factor
        d['energy_counted_back'] = self.energy_counted_back
        d['pose_error'] = self.pose_error
        d['paper'] = PAPER_FIGURES
        return d


def default_mission() -> str:
    """Return the paper's mission (config/missions/paper.yaml), the batch's default."""
    return os.path.join(default_missions_dir(), 'paper.yaml')


def _steps(rate: float, dt: float, name: str) -> int:
    """Plant steps per period of ``rate`` [Hz]; the period must be a whole number of them."""
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise ValueError(f'{name} must be a finite number > 0 [Hz], got {rate!r}')
    k = round(1.0 / (rate * dt))
    if k < 1 or abs(k * rate * dt - 1.0) > 1e-6:
        raise ValueError(f'{name} {rate:g} Hz: its period must be a whole number of plant '
                         f'steps of {dt * 1e3:g} ms (e.g. {1.0 / dt:g}, {0.25 / dt:g} or '
                         f'{0.1 / dt:g} Hz)')
    return k


def _delay_steps(delay: float, dt: float) -> int:
    if not (isinstance(delay, (int, float)) and math.isfinite(delay) and delay >= 0):
        raise ValueError(f'command_delay must be a finite number >= 0 [s], got {delay!r}')
    k = round(delay / dt)
    if abs(k * dt - delay) > 1e-9 + 1e-6 * delay:
        raise ValueError(f'command_delay {delay:g} s must be a whole number of plant steps of '
                         f'{dt * 1e3:g} ms')
    return k


def run_mission(mission=None, params: MostsParams | None = None, losses: bool = False,
                options: PlantOptions | None = None, keep_traces: bool = False,
                case: str = 'A', diffdrive_vehicle_inertia: bool = False,
                reference_rate: float | None = REFERENCE_RATE,
                control_rate: float = CONTROL_RATE, command_delay: float = 0.0,
                runner_config: RunnerConfig | None = None,
                sequencer_config: SequencerConfig | None = None,
                on_step: Callable[[Plant], None] | None = None,
                on_output: Callable[[float, RunnerOutput], None] | None = None,
                force_source: str = 'state') -> BatchResult:
    """
    Run a mission (path, YAML text or Mission) through runner + sequencer + law + plant.

    ``reference_rate`` [Hz] (default the variator planner's, interfaces.REFERENCE_RATE;
    None: every plant step): the runner and the sequencer step, with the plant's state of
    that instant. ``control_rate`` [Hz] (default interfaces.CONTROL_RATE): the shift law
    computes its force from the state and the reference moved along its derivatives to
    now (:func:`scvt_core.control.advance_reference`), held until its next step. Both
    periods must be whole numbers of plant steps. ``command_delay`` [s] (a whole number of
    plant steps): shift and pivot-switch commands computed at t are applied from
    t + command_delay. The mission ends when the runner finishes (the plan clock waits
    for each switch), or OVERTIME after the plan's duration.

    ``force_source`` 'state': the law takes the plant's F_i, F_o (as the simulated plant
    publishes them); 'estimate': it estimates them from the motor current and the shaft
    speeds, as on hardware (shift_controller.yaml's estimator settings, the spin loss
    subtracted when the plant's is on).

    Observers (a bag of the run, a trace): ``on_step(plant)`` after every plant step (and
    once before the first), ``on_output(t, output)`` after every runner step.

    The differential drive is evaluated twice on the plan's wheel speeds: as the paper
    models it (its load is the 2.5215 Nm load torque and the motor inertia;
    ``diffdrive_vehicle_inertia=False``, the headline figure) and with the 50 kg
    vehicle's inertia at its wheels as well (``diffdrive_energy_other``). MOSTS always
    carries the vehicle's inertia (reflected through the S-CVT ratio it costs little).
    """
    params = params or load_parameters()
    mission = default_mission() if mission is None else mission
    plan = plan_mission(mission, params, predict=False)
    if options is None:
        options = PlantOptions(losses=losses)
    dt = options.step
    ref_every = 1 if reference_rate is None else _steps(reference_rate, dt, 'reference_rate')
    ctl_every = _steps(control_rate, dt, 'control_rate')
    delay = _delay_steps(command_delay, dt)
    plant = Plant(params, options)
    pred = MotorSpeedPredictor(params, friction=options.losses and options.bearing_friction)
    runner = MissionRunner(plan, runner_config, predictor=pred)
    seq = PivotSequencer(sequencer_config or SequencerConfig(
        current_limit=params.pivot.current_limit))
    spin = options.losses and options.spin_loss
    loop = ShiftLoop(params, LoopConfig(gains=CASES[case], rate=control_rate,
                                        force_source=force_source, spin_loss=spin,
                                        estimator_method=_ESTIMATOR[options.force_model],
                                        command_latency=command_delay))
    estimate = force_source == 'estimate'
    on_motor, on_switch = loop.on_motor, loop.on_switch
    nan = math.nan
    s = plant.state
    # traces as lists (a list append costs less than a numpy item store), arrays at the end.
    # Time and voltage are not recorded per step: the plant's clock advances by exactly
    # dt each step (rebuilt below by the same additions in the same order) and the supply
    # voltage is held (the batch never changes it); both checked at the end.
    t0, v0 = s.t, s.armature_voltage
    I, W, TH = [s.armature_current], [s.motor_speed], [s.variator_angle]
    max_err = 0.0
    slip_steps = 0
    dist = 0.0
    attempts = 0
    pending = None                  # segment index of the switch the sequencer works on
    commands = deque()              # (plant step from which it applies, kind, value)
    track = False
    out = None
    n_max = int(math.ceil((plan.duration + OVERTIME) / dt))
    wall0 = _time.perf_counter()
    # bound once: the loop runs ~22000 times per mission
    on_state, on_reference = loop.on_state, loop.on_reference
    set_pivot, set_shift, step = plant.set_pivot_command, plant.set_shift_command, plant.step
    hypot = math.hypot
    i_app, w_app, th_app = I.append, W.append, TH.append
    runner.observe_motor_speed(t0, s.motor_speed)
    runner.start(t0)
    if on_step is not None:
        on_step(plant)
    k = 0
    for k in range(n_max):
        t = s.t
        if k % ref_every == 0:
            lo, ro = s.output_speed_left, s.output_speed_right
            runner.observe_motor_speed(t, s.motor_speed)
            runner.observe_wheels(t, lo, ro)
            runner.observe_wheel_positions(s.wheel_angle_left, s.wheel_angle_right)
            seq.observe_wheels(t, lo, ro)
            seq.observe_switch(SwitchFeedback(t, s.pivot_mode, s.pivot_motor_direction != 0,
                                              s.pivot_motor_direction, s.pivot_current,
                                              s.end_stop))
            out = runner.step(t)
            if on_output is not None:
                on_output(t, out)
            if out.finished:
                break
            req = out.switch_request
            if req is not None:
                attempts += 1
                decision = seq.request(req.target, t)
                if decision.accepted:
                    pending = req.segment_index
                else:
                    runner.switch_result(req.segment_index, False, decision.reason)
            so = seq.step(t)
            if so.event is not None and pending is not None:
                runner.switch_result(pending, so.event.success, so.event.message)
                pending = None
            runner.observe_sequencer(t, so.state, so.detail)
            commands.append((k + delay, _PIVOT, so.direction))
            on_reference(t, REFERENCE_TRACK if out.track else REFERENCE_REGULATE,
                         out.theta_d, out.theta_dot_d, out.theta_ddot_d)
            track = out.track
        th = s.variator_angle
        if k % ctl_every == 0:
            if estimate:                 # as on hardware: no force sensor
                on_switch(s.pivot_mode)
                on_motor(t, t, s.armature_current, s.motor_speed)
            step_out = on_state(t, 0.0, t, th, s.variator_velocity, s.output_speed_left,
                                s.output_speed_right, nan if estimate else s.input_force,
                                nan if estimate else s.output_force)
            if track and not step_out.hold:
                err = abs(step_out.tracking_error)
                if err > max_err:
                    max_err = err
            commands.append((k + delay, _SHIFT, None if step_out.hold
                             else step_out.shifting_force))
        while commands and commands[0][0] <= k:
            _, kind, value = commands.popleft()
            if kind == _SHIFT:
                if value is None:
                    set_shift(MODE_HOLD)
                else:
                    set_shift(MODE_FORCE, value)
            else:
                set_pivot(value)
        xa, ya = s.x, s.y
        step()
        if on_step is not None:
            on_step(plant)
        dist += hypot(s.x - xa, s.y - ya)
        if s.slip:
            slip_steps += 1
        i_app(s.armature_current)
        w_app(s.motor_speed)
        th_app(s.variator_angle)
    else:
        k = n_max
    n = k                            # plant steps run
    wall = _time.perf_counter() - wall0
    # (np.add.accumulate adds in sequence, as the plant's clock did: the same floats)
    T = np.add.accumulate(np.concatenate(([t0], np.full(n, dt))))
    V = np.full(n + 1, v0)
    if T[-1] != s.t or s.armature_voltage != v0:
        raise RuntimeError('batch: the plant clock or its voltage did not follow the batch '
                           f'(t {s.t!r} vs {T[-1]!r}, voltage {s.armature_voltage!r} vs {v0!r})')
    I, W, TH = (np.array(a, dtype=float) for a in (I, W, TH))
    energy = integrate_energy(T, V, I, max_gap=1.5 * dt).energy
    recharge = flywheel_recharge(params.motor, W[0], W[-1])
    finished = out is not None and out.finished
    # differential drive on the plan's wheel speeds, over the plan's time
    n_plan = int(math.ceil(plan.duration / dt - 1e-9))
    tt = np.add.accumulate(np.concatenate(([t0], np.full(n_plan, dt))))
    ws_ref = plan.wheel_arrays(tt)[0]
    wl = np.where(plan.pivot_mask(tt), -ws_ref, ws_ref)
    dd_kw = {'friction': options.losses and options.bearing_friction,
             'load_model': options.load_model}
    dd = DiffDriveBaseline(params, vehicle_inertia=diffdrive_vehicle_inertia,
                           **dd_kw).simulate(tt, wl, ws_ref)
    dd_other = DiffDriveBaseline(params, vehicle_inertia=not diffdrive_vehicle_inertia,
                                 **dd_kw).simulate(tt, wl, ws_ref)
    end = plan.sample(plan.duration, prediction=False)
    res = BatchResult(
        mission=plan.mission.name, losses=options.losses, duration=float(T[-1] - t0),
        planned_duration=plan.duration, steps=n, wall_time=wall,
        result=out.result if finished else None, fault=out.fault if finished else None,
        message=(out.message if finished else
                 f'not finished {OVERTIME:g} s after the planned {plan.duration:.3f} s'),
        energy=energy, flywheel_recharge=recharge, diffdrive_energy=dd.energy,
        ratio=(energy + recharge) / dd.energy if dd.energy > 0 else math.nan,
        motor_speed_min_rpm=float(W.min() * RPM), motor_speed_max_rpm=float(W.max() * RPM),
        peak_current=float(np.max(np.abs(I))),
        start_current_peak=float(np.max(np.abs(I[T <= t0 + 0.5]))),
        diffdrive_peak_current=dd.peak_current,
        diffdrive_start_current_peak=float(np.max(np.abs(dd.current[:, tt <= t0 + 0.5]))),
        diffdrive_saturated=dd.saturated,
        diffdrive_vehicle_inertia=diffdrive_vehicle_inertia,
        diffdrive_energy_other=dd_other.energy,
        diffdrive_peak_current_other=dd_other.peak_current,
        final_pose=(s.x, s.y, s.yaw), planned_pose=(end.x, end.y, end.yaw),
        distance=dist, max_tracking_error=max_err,
        variator_angle_range_deg=(float(np.degrees(TH.min())), float(np.degrees(TH.max()))),
        slip_steps=int(slip_steps), control_rate=float(control_rate),
        reference_rate=None if reference_rate is None else float(reference_rate),
        command_delay=float(command_delay), switch_attempts=attempts,
        energy_terms=plant.energy_balance())
    if keep_traces:
        res.traces = {'t': T, 'voltage': V, 'current': I, 'motor_speed': W, 'theta': TH,
                      't_plan': tt, 'diffdrive_current': dd.current,
                      'diffdrive_voltage': dd.voltage}
    return res


def format_result(r: BatchResult) -> str:
    pf = PAPER_FIGURES
    ref = 'every plant step' if r.reference_rate is None else f'{r.reference_rate:g} Hz'
    outcome = r.result.value if r.result is not None else 'unfinished'
    fault = f', {r.fault.value}' if r.fault is not None else ''
    lines = [
        f"mission '{r.mission}', losses {'on' if r.losses else 'off (ideal)'}: "
        f'{r.duration:.3f} s simulated (plan {r.planned_duration:.3f} s) in {r.wall_time:.2f} s '
        f'({r.realtime_factor:.0f}x real time); law {r.control_rate:g} Hz, reference {ref}, '
        f'command delay {r.command_delay * 1e3:g} ms',
        f'  result                {outcome}{fault}: {r.message} '
        f'({r.switch_attempts} switch requests)',
        f'  MOSTS energy          {r.energy_counted_back:9.2f} J   counted back to the start '
        f'speed (paper sim {pf["mosts_sim"]} J, experiment {pf["mosts_experiment"]} J)',
        f'    raw integral |e i|  {r.energy:9.2f} J   '
        f'+ flywheel recharge {r.flywheel_recharge:.2f} J',
        f'  differential drive    {r.diffdrive_energy:9.2f} J   (paper {pf["diffdrive_sim"]} J; '
        f'{"with" if r.diffdrive_vehicle_inertia else "without"} vehicle inertia; '
        f'{"without" if r.diffdrive_vehicle_inertia else "with"} it: '
        f'{r.diffdrive_energy_other:.2f} J, '
        f'peak {r.diffdrive_peak_current_other:.1f} A)',
        f'  ratio MOSTS/diff      {r.ratio:9.3f}     '
        f'(paper {pf["mosts_sim"] / pf["diffdrive_sim"]:.3f})',
        f'  motor speed           {r.motor_speed_min_rpm:.0f} .. {r.motor_speed_max_rpm:.0f} rpm '
        '(paper 6500..7000)',
        f'  current peak          MOSTS {r.peak_current:.2f} A '
        f'(start {r.start_current_peak:.2f} A), '
        f'diff drive {r.diffdrive_peak_current:.2f} A '
        f'(start {r.diffdrive_start_current_peak:.2f} A)',
        f'  variator angle        {r.variator_angle_range_deg[0]:.2f} .. '
        f'{r.variator_angle_range_deg[1]:.2f} deg, max tracking error '
        f'{math.degrees(r.max_tracking_error):.3f} deg, slip steps {r.slip_steps}',
        f'  final pose            x {r.final_pose[0]:.3f} m, y {r.final_pose[1]:.3f} m, yaw '
        f'{math.degrees(r.final_pose[2]):.2f} deg (plan {r.planned_pose[0]:.3f}, '
        f'{r.planned_pose[1]:.3f}, {math.degrees(r.planned_pose[2]):.2f} deg; off by '
        f'{r.pose_error:.3f} m); path {r.distance:.3f} m',
        '  energy terms [J]      ' + ', '.join(f'{k} {v:.2f}' for k, v in r.energy_terms.items()),
    ]
    if r.diffdrive_saturated:
        lines.append(f'  WARNING: the differential drive needed more than the supply voltage '
                     f'in {r.diffdrive_saturated} samples')
    return '\n'.join(lines)


def main(argv=None) -> int:
    """0: the mission succeeded; 1: it did not (fault and message printed); 2: bad input."""
    ap = argparse.ArgumentParser(prog='batch_mission',
                                 description=__doc__.strip().split('\n')[0])
    ap.add_argument('--mission', default=None,
                    help='mission YAML (default config/missions/paper.yaml)')
    ap.add_argument('--params', default=None, help='parameter file (default config/mosts.yaml)')
    ap.add_argument('--losses', action='store_true', help='spin loss + bearing friction on')
    ap.add_argument('--no-spin-loss', action='store_true', help='with --losses: no spin loss')
    ap.add_argument('--no-friction', action='store_true',
                    help='with --losses: no bearing friction')
    ap.add_argument('--no-slip', action='store_true', help='no traction limit')
    ap.add_argument('--force-model', choices=FORCE_MODELS, default=PlantOptions.force_model,
                    help='F_i, F_o of eq. 3 in the plant (see scvt_core.plant)')
    ap.add_argument('--force-source', choices=('state', 'estimate'), default='state',
                    help="the law's F_i, F_o: the plant's ('state', the simulated plant) or "
                    "estimated from current and speeds ('estimate', as on hardware)")
    ap.add_argument('--step', type=float, default=1e-3, help='RK4 step [s]')
    ap.add_argument('--case', choices=('A', 'B'), default='A')
    ap.add_argument('--control-rate', type=float, default=CONTROL_RATE,
                    help='shift law rate [Hz]')
    ap.add_argument('--reference-rate', type=float, default=REFERENCE_RATE,
                    help='runner and sequencer rate [Hz]')
    ap.add_argument('--command-delay', type=float, default=0.0,
                    help='delay of the shift and pivot commands [s]')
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
                        diffdrive_vehicle_inertia=a.diffdrive_vehicle_inertia,
                        reference_rate=a.reference_rate, control_rate=a.control_rate,
                        command_delay=a.command_delay, force_source=a.force_source)
    except (MissionError, ParameterError, ValueError, OSError) as exc:
        print(f'batch_mission: {exc}', file=sys.stderr)
        return 2
    try:
        if a.json:
            print(json.dumps(r.as_dict(), indent=1, default=float))
        else:
            print(format_result(r))
    except BrokenPipeError:          # e.g. piped into `head`
        sys.stderr.close()
    return 0 if r.result == MissionResult.SUCCEEDED else 1


if __name__ == '__main__':
    sys.exit(main())

"""
The report of a least-energy plan (pure Python).

It shows both profiles, the saving against the sine plan and where it comes from, in the
energy model the plan was optimised in (:mod:`scvt_core.planning.optimal_model`).

    python -m scvt_core.planning.optimal MISSION.yaml [--params FILE] [--ideal]
        [--raw] [--as-given] [--json]

Every run and turn of the mission is made least_energy unless ``--as-given`` (then the
mission's own ``profile`` choices hold); ``--ideal``: the model without losses (the
paper's ideal case); ``--raw``: optimised for E over the mission alone, not counted back
to the starting motor speed. The breakdown of the saving in E = int |e i| dt (sine minus
least-energy, each term of E = copper + load work + spin + friction - flywheel, see
optimal_model):

- flywheel: the motor's kinetic energy the plan leaves spent at its end (the motor
  ends slower). It is owed, not saved: the motor draws it back once the mission is over,
  which is why the report also gives the saving counted back to the starting motor
  speed (+ energy.flywheel_recharge, the batch's headline figure);
- copper: R_a i^2, lower when the current is steadier; no current that draws the same
  charge in the same time has less than R_a (int i dt)^2 / T (its floor: the charge at a
  constant current), so copper minus its floor bounds what a steadier current can save;
- spin at neutral and spin above neutral: the spin loss the six contacts would have at
  theta = 0 at the same motor speed, and what the variator angle adds to it;
- load work (the load torque times the wheel rotation: the same for both) and friction.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import numpy as np

from .mission import load_mission, MissionError
from .optimal import OptimalConfig, RPM
from .optimal_model import TERMS
from .plan import Plan, plan_mission
from .profile import ProfileKind
from ..energy import flywheel_recharge
from ..params import load_parameters, ParameterError

__all__ = ['least_energy_mission', 'compare', 'format_report', 'main']

PROFILE_POINTS = 11          # tau/T = 0, 0.1, ..., 1 in the profile table


def least_energy_mission(mission):
    """Return the mission with every run and turn least_energy."""
    segs = tuple(s if not hasattr(s, 'profile') else dataclasses.replace(s, profile=None)
                 for s in mission.segments)
    return dataclasses.replace(mission, segments=segs, profile=ProfileKind.LEAST_ENERGY)


def _plan_figures(model, plan: Plan, omega0: float, step: float) -> dict:
    pe = model.plan(plan, step, omega0)
    segs = []
    r_w = plan.params.vehicle.wheel_radius
    for seg, se in zip(plan.segments, pe.segments):
        d = {'index': seg.index, 'type': seg.type.value, 'label': seg.label,
             'duration': seg.duration, **se.terms,
             'omega_min': float(se.omega.min()), 'omega_end': float(se.omega[-1]),
             'theta_max_deg': float(np.degrees(np.max(np.abs(se.theta))))}
        if seg.profile is not None:
            x = np.linspace(0.0, seg.duration, PROFILE_POINTS)
            d.update(profile=seg.profile.kind.value,
                     peak_speed=seg.profile.peak_speed * r_w,
                     peak_acceleration=seg.profile.peak_acceleration * r_w,
                     wheel_speed=[float(v) for v in seg.profile.evaluate(x)[1]])
        segs.append(d)
    t = np.concatenate([se.t for se in pe.segments])
    i = np.concatenate([se.current for se in pe.segments])
    keep = np.r_[True, np.diff(t) > 0]            # (segment ends are the next one's start)
    charge = float(np.trapezoid(i[keep], t[keep]))
    floor = model.motor.copper_loss(charge / plan.duration) * plan.duration
    return {'terms': pe.terms, 'omega_start': pe.omega_start, 'omega_end': pe.omega_end,
            'charge': charge, 'copper_floor': floor,
            'omega_min': pe.omega_min, 'omega_max': pe.omega_max,
            'energy_counted_back': pe.total() + flywheel_recharge(
                plan.params.motor, pe.omega_start, pe.omega_end),
            'segments': segs}


def compare(plan: Plan) -> dict:
    """
    Return the figures of a least-energy ``plan`` (Plan.optimisation set) against its sine plan.

    They are computed in the model it was optimised in, on the check grid.
    """
    res = plan.optimisation
    if res is None:
        raise ValueError('the plan has no least_energy move (Plan.optimisation is None)')
    cfg = res.config
    model = cfg.model(plan.params)
    sine = dataclasses.replace(plan, segments=list(res.baseline), optimisation=None)
    a = _plan_figures(model, sine, res.omega0, cfg.check_step)
    b = _plan_figures(model, plan, res.omega0, cfg.check_step)
    ta, tb = a['terms'], b['terms']
    saving = {k: ta[k] - tb[k] for k in TERMS}
    breakdown = {
        'flywheel': -saving['flywheel'], 'copper': saving['copper'],
        'spin_neutral': saving['spin_neutral'],
        'spin_above_neutral': saving['spin'] - saving['spin_neutral'],
        'load': saving['load'], 'friction': saving['friction']}
    breakdown['rest'] = saving['energy'] - sum(breakdown.values())
    lim = plan.mission.limits
    return {
        'mission': plan.mission.name, 'losses': cfg.losses, 'spin_form': cfg.spin_form,
        'count_back': cfg.count_back,
        'check_step': cfg.check_step, 'planning_time': res.wall_time,
        'duration': plan.duration, 'omega0': res.omega0, 'reverted': res.reverted,
        'moves': [dataclasses.asdict(m) | {'profile': m.profile.value} for m in res.moves],
        'sine': a, 'least_energy': b,
        'energy_sine': ta['energy'], 'energy_least': tb['energy'],
        'saving': saving['energy'],
        'saving_percent': 100.0 * saving['energy'] / ta['energy'] if ta['energy'] else 0.0,
        'breakdown': breakdown,
        'saving_counted_back': a['energy_counted_back'] - b['energy_counted_back'],
        'band_rpm': (lim.motor_speed_min_rpm, lim.motor_speed_max_rpm)}


def format_report(d: dict) -> str:
    a, b = d['sine'], d['least_energy']
    model = ('losses on (spin loss, ' + d['spin_form'] + ' form; motor friction)' if d['losses']
             else 'ideal (no losses)')
    aim = ('E counted back to the start speed' if d['count_back']
           else 'E = int |e i| dt over the mission')
    lines = [
        f"least-energy profiles of mission '{d['mission']}' ({d['duration']:.3f} s), least "
        f"{aim}, energy model {model}, RK4 {d['check_step'] * 1e3:g} ms",
        f"  planned in {d['planning_time']:.2f} s; motor speed at the start "
        f"{d['omega0']:.1f} rad/s ({d['omega0'] * RPM:.0f} rpm)"
        + ('; the optimised plan cost more in total: all moves kept the sine'
           if d['reverted'] else ''),
        '',
        f"  {'segment':28s} {'profile':13s} {'E sine':>9s} {'E least':>9s} "
        f"{'peak m/s':>13s} {'peak m/s^2':>13s} {'theta max deg':>13s}"]
    for sa, sb in zip(a['segments'], b['segments']):
        prof = sb.get('profile', '-')
        peak = (f"{sa['peak_speed']:5.2f}/{sb['peak_speed']:5.2f}  "
                f"{sa['peak_acceleration']:5.2f}/{sb['peak_acceleration']:5.2f}"
                if 'profile' in sb else f"{'':13s} {'':13s}")
        lines.append(f"  {sb['label'][:28]:28s} {prof:13s} {sa['energy']:9.2f} "
                     f"{sb['energy']:9.2f} {peak} {sa['theta_max_deg']:6.2f}/"
                     f"{sb['theta_max_deg']:5.2f}")
    bd = d['breakdown']
    lines += [
        '',
        f"  whole mission     sine {d['energy_sine']:.2f} J, least-energy "
        f"{d['energy_least']:.2f} J: saving {d['saving']:.2f} J ({d['saving_percent']:.2f} %)",
        '  where it comes from (sine - least-energy) [J]:',
        f"    flywheel          {bd['flywheel']:+8.2f}  (the motor ends at {b['omega_end']:.1f} "
        f"instead of {a['omega_end']:.1f} rad/s: owed, drawn back after the mission)",
        f"    copper R i^2      {bd['copper']:+8.2f}  (above its floor, the same charge at a "
        f"constant current: sine {a['terms']['copper'] - a['copper_floor']:.2f}, least-energy "
        f"{b['terms']['copper'] - b['copper_floor']:.2f})",
        f"    spin at neutral   {bd['spin_neutral']:+8.2f}",
        f"    spin above neutral{bd['spin_above_neutral']:+8.2f}  (the variator angle's share "
        'of the spin loss)',
        f"    load work         {bd['load']:+8.2f}",
        f"    friction          {bd['friction']:+8.2f}",
        f"    rest              {bd['rest']:+8.2f}  (discretisation; |e i| = e i here)",
        f"  counted back to the start speed (+ the flywheel's recharge): sine "
        f"{a['energy_counted_back']:.2f} J, least-energy {b['energy_counted_back']:.2f} J: "
        f"saving {d['saving_counted_back']:.2f} J",
        f"  motor speed       sine {a['omega_min'] * RPM:.0f}..{a['omega_max'] * RPM:.0f} rpm, "
        f"least-energy {b['omega_min'] * RPM:.0f}..{b['omega_max'] * RPM:.0f} rpm (band "
        f"{d['band_rpm'][0]:.0f}..{d['band_rpm'][1]:.0f} rpm)",
        '',
        '  wheel speed [rad/s] at tau/T = ' + ', '.join(
            f'{x:g}' for x in np.linspace(0.0, 1.0, PROFILE_POINTS).round(2))]
    for sa, sb in zip(a['segments'], b['segments']):
        if 'wheel_speed' not in sb:
            continue
        for name, s in (('sine', sa), ('least', sb)):
            lines.append(f"    {sb['label'][:14]:14s} {name:6s} "
                         + ' '.join(f'{v:6.2f}' for v in s['wheel_speed']))
    lines.append('  per move (optimisation grid: move energy + g omega_end, g = dE_rest/domega):')
    for m in d['moves']:
        lines.append(f"    {m['label'][:14]:14s} {m['profile']:13s} "
                     f"{m['objective_sine']:10.3f} -> {m['objective']:10.3f} J, g "
                     f"{m['end_value']:+.3f} J s/rad, "
                     f"{m['iterations']} iterations: {m['message']}")
    return '\n'.join(lines)


def main(argv=None) -> int:
    """0, or 2 on bad input (the reason on stderr)."""
    ap = argparse.ArgumentParser(prog='python -m scvt_core.planning.optimal',
                                 description='least-energy profiles of a mission: the report')
    ap.add_argument('mission', help='mission YAML')
    ap.add_argument('--params', default=None, help='parameter file (default config/mosts.yaml)')
    ap.add_argument('--ideal', action='store_true', help='energy model without losses')
    ap.add_argument('--as-given', action='store_true',
                    help="keep the mission's own profile choices")
    ap.add_argument('--raw', action='store_true',
                    help='optimise E over the mission alone (not counted back to the start '
                         'speed)')
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)
    try:
        params = load_parameters(a.params)
        mission = load_mission(a.mission)
        if not a.as_given:
            mission = least_energy_mission(mission)
        plan = plan_mission(mission, params, predict=False,
                            optimal=OptimalConfig(losses=not a.ideal,
                                                  count_back=not a.raw))
        d = compare(plan)
    except (MissionError, ParameterError, ValueError, OSError) as exc:
        print(f'optimal: {exc}', file=sys.stderr)
        return 2
    try:
        print(json.dumps(d, indent=1, default=float) if a.json else format_report(d))
    except BrokenPipeError:
        sys.stderr.close()
    return 0

"""
Mission files of MOSTS: straight runs and pivots with timing constraints.

Pure Python (no rclpy). A mission is a YAML mapping (files live in config/missions/)::

    name: paper                 # required, a short name (goes into mission/state)
    description: free text      # optional
    duration: 22.0              # optional [s]: the whole mission must take exactly this
                                # long (checked by the planner, +-1 ms)
    profile: sine               # optional: the wheel-speed profile of every run and turn
                                # that names none: sine (default, the paper's sine ramps)
                                # or least_energy (the least electrical energy in the
                                # same time, scvt_core.planning.optimal)
    limits:                     # optional; any omitted key keeps its default (MissionLimits)
      max_speed: 4.0            # wheel rim speed limit [m/s]
      max_acceleration: 3.5     # rim acceleration limit [m/s^2] (the traction limit of the
                                # S-CVT is applied on top, from config/mosts.yaml)
      ramp_fraction: 0.3        # preferred sine-ramp time as a fraction of a run's time
      traction_fraction: 0.9    # usable share of the traction limit T_max = r mu_s N
      max_variator_fraction: 0.9  # usable share of the variator angle range
      motor_speed_min_rpm: 6500 # motor speed band [rpm] (the paper's 6500-7000 rpm):
      motor_speed_max_rpm: 7000 # checked for least_energy runs and turns (the sine ramps
                                # are the paper's fixed rule: their motor speed is predicted,
                                # not refused)
    segments:                   # required, a non-empty list, run in order
      - type: straight          # drive straight ahead (or back with reverse: true)
        label: run 1            # optional (default "<type> <n>")
        distance: 6.5           # [m] > 0, required
        time: 4.0               # [s] > 0: run takes exactly this long; or omit it and ...
        max_speed: 2.5          # [m/s] ... the run is as fast as this and the limits allow
        ramp_time: 1.2          # optional [s]: duration of each sine-shaped ramp (with
                                # least_energy: of the sine move it is compared with)
        reverse: false          # optional: drive backwards
        profile: least_energy   # optional: this run's profile (sine or least_energy);
                                # default the mission's `profile`
      - type: pivot             # turn about the robot's centre
        angle_deg: 90.0         # magnitude in degrees (0, 360]; or `angle:` in radians
        direction: ccw          # ccw (counter-clockwise, REP-103 +z) or cw
        time: 0.75              # optional [s]: the turn itself (switch periods excluded)
        max_speed: 1.0          # optional [m/s] rim speed limit of the turn
        switch_time: 2.0        # optional [s]: each pivot-switch period; default
                                # pivot.switch_time of config/mosts.yaml
        profile: sine           # optional, as for a straight run
      - type: wait              # stand still at neutral
        time: 1.0               # [s] > 0

A pivot expands into three plan segments: switch to pivot (switch_time), the turn,
switch back to drive (switch_time). A least_energy run or turn takes the time its sine
move takes (its ``time``, or the shortest the limits allow with ``max_speed``) and keeps
the switch periods; only the shape of its wheel speed changes (a wait has no profile).
Every number must be finite; unknown keys, wrong types, non-positive distances or times,
a ``profile`` other than sine or least_energy are refused with a :class:`MissionError`
that names the entry (``segments[2] (pivot 'pivot 1')``) and the reason. Whether the timings
are reachable with the motor, the ratio range and the traction limit is checked when the
plan is made (:func:`scvt_core.planning.plan.plan_mission`), which raises the same error.
The kind of an entry is an :class:`EntryType`.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from enum import StrEnum
import math
import os
from typing import Any, ClassVar, Mapping

import yaml

from .profile import ProfileKind

__all__ = ['MissionError', 'MissionLimits', 'EntryType', 'StraightSegment', 'PivotSegment',
           'WaitSegment', 'Mission', 'load_mission', 'parse_mission', 'mission_to_yaml',
           'one_pivot_mission', 'default_missions_dir', 'SEGMENT_TYPES']


class EntryType(StrEnum):
    """The ``type`` of a mission entry (its value is the YAML spelling)."""

    STRAIGHT = 'straight'
    PIVOT = 'pivot'
    WAIT = 'wait'


class MissionError(ValueError):
    """An invalid mission; the message names the entry and the reason."""

    def __init__(self, message: str, entry: str | None = None):
        self.entry = entry
        super().__init__(f'{entry}: {message}' if entry else message)


@dataclass(frozen=True)
class MissionLimits:
    max_speed: float = 4.0            # rim speed [m/s]
    max_acceleration: float = 3.5     # rim acceleration [m/s^2]
    ramp_fraction: float = 0.3        # preferred ramp time / run time
    traction_fraction: float = 0.9    # share of T_max = r mu_s N the plan may use
    max_variator_fraction: float = 0.9  # share of the variator range the plan may use
    motor_speed_min_rpm: float = 6500.0  # motor speed band of least_energy moves [rpm]
    motor_speed_max_rpm: float = 7000.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not _is_number(v) or not math.isfinite(v) or v <= 0:
                raise MissionError(f'{f.name} must be a finite number > 0, got {v!r}',
                                   'limits')
        for name in ('traction_fraction', 'max_variator_fraction'):
            if getattr(self, name) > 1.0:
                raise MissionError(f'{name} must be <= 1, got {getattr(self, name)}', 'limits')
        if self.ramp_fraction > 0.5:
            raise MissionError(f'ramp_fraction must be <= 0.5 (two ramps per run), got '
                               f'{self.ramp_fraction}', 'limits')
        if self.motor_speed_min_rpm >= self.motor_speed_max_rpm:
            raise MissionError(f'motor_speed_min_rpm {self.motor_speed_min_rpm} must be '
                               f'below motor_speed_max_rpm {self.motor_speed_max_rpm}',
                               'limits')


@dataclass(frozen=True)
class StraightSegment:
    label: str
    distance: float                   # [m] > 0
    time: float | None = None         # [s]
    max_speed: float | None = None    # [m/s]
    ramp_time: float | None = None    # [s]
    reverse: bool = False
    profile: ProfileKind | None = None  # None: the mission's
    type: ClassVar[EntryType] = EntryType.STRAIGHT  # noqa: A003 - the YAML key `type`


@dataclass(frozen=True)
class PivotSegment:
    label: str
    angle: float                      # signed heading change [rad], + = counter-clockwise
    time: float | None = None         # [s] turn only
    max_speed: float | None = None    # rim speed [m/s]
    ramp_time: float | None = None    # [s]
    switch_time: float | None = None  # [s] each switch period; None = pivot.switch_time
    profile: ProfileKind | None = None  # None: the mission's
    type: ClassVar[EntryType] = EntryType.PIVOT  # noqa: A003 - the YAML key `type`

    @property
    def direction(self) -> str:
        return 'ccw' if self.angle > 0 else 'cw'


@dataclass(frozen=True)
class WaitSegment:
    label: str
    time: float                       # [s]
    type: ClassVar[EntryType] = EntryType.WAIT  # noqa: A003 - the YAML key `type`


SEGMENT_TYPES = {EntryType.STRAIGHT: StraightSegment, EntryType.PIVOT: PivotSegment,
                 EntryType.WAIT: WaitSegment}


@dataclass(frozen=True)
class Mission:
    name: str
    segments: tuple
    description: str = ''
    duration: float | None = None
    limits: MissionLimits = field(default_factory=MissionLimits)
    source: str = ''                  # file path or '<text>'
    profile: ProfileKind = ProfileKind.SINE   # of the runs and turns that name none

    def entry_name(self, index: int) -> str:
        s = self.segments[index]
        return f"segments[{index}] ({s.type} '{s.label}')"

    def profile_of(self, index: int) -> ProfileKind | None:
        """Return the profile of entry ``index``: its own, else the mission's (None: a wait)."""
        s = self.segments[index]
        if isinstance(s, WaitSegment):
            return None
        return self.profile if s.profile is None else s.profile


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


_TOP_KEYS = {'name', 'description', 'duration', 'limits', 'segments', 'profile'}
_KEYS = {
    EntryType.STRAIGHT: {'type', 'label', 'distance', 'time', 'max_speed', 'ramp_time',
                         'reverse', 'profile'},
    EntryType.PIVOT: {'type', 'label', 'angle', 'angle_deg', 'direction', 'time', 'max_speed',
                      'ramp_time', 'switch_time', 'profile'},
    EntryType.WAIT: {'type', 'label', 'time'},
}


def _number(d: Mapping, key: str, entry: str, required: bool = False, positive: bool = True):
    if key not in d or d[key] is None:
        if required:
            raise MissionError(f"'{key}' is required", entry)
        return None
    v = d[key]
    if not _is_number(v):
        raise MissionError(f"'{key}' must be a number, got {v!r}", entry)
    v = float(v)
    if not math.isfinite(v):
        raise MissionError(f"'{key}' must be finite, got {v}", entry)
    if positive and v <= 0:
        raise MissionError(f"'{key}' must be > 0, got {v}", entry)
    return v


def _profile(d: Mapping, entry: str) -> ProfileKind | None:
    v = d.get('profile')
    if v is None:
        return None
    if not isinstance(v, str) or v not in tuple(ProfileKind):
        raise MissionError(f"'profile' must be one of {', '.join(ProfileKind)}, got {v!r}",
                           entry)
    return ProfileKind(v)


def _check_keys(d: Mapping, allowed: set, entry: str):
    unknown = sorted(str(k) for k in d if k not in allowed)
    if unknown:
        raise MissionError(f'unknown key(s) {", ".join(unknown)}; allowed: '
                           f'{", ".join(sorted(allowed))}', entry)


def _parse_segment(i: int, d: Any):
    entry = f'segments[{i}]'
    if not isinstance(d, Mapping):
        raise MissionError(f'must be a mapping with a type, got {type(d).__name__}', entry)
    typ = d.get('type')
    if not isinstance(typ, str) or typ not in SEGMENT_TYPES:
        raise MissionError(f"'type' must be one of {', '.join(SEGMENT_TYPES)}, got {typ!r}",
                           entry)
    typ = EntryType(typ)
    label = d.get('label', f'{typ} {i + 1}')
    if not isinstance(label, str) or not label.strip():
        raise MissionError(f"'label' must be a non-empty string, got {label!r}", entry)
    entry = f"segments[{i}] ({typ} '{label}')"
    _check_keys(d, _KEYS[typ], entry)
    if typ == EntryType.WAIT:
        return WaitSegment(label=label, time=_number(d, 'time', entry, required=True))
    t = _number(d, 'time', entry)
    vmax = _number(d, 'max_speed', entry)
    ramp = _number(d, 'ramp_time', entry)
    if t is None and vmax is None:
        raise MissionError("give 'time' (exact duration) or 'max_speed' (as fast as allowed)",
                           entry)
    if ramp is not None and t is not None and ramp > 0.5 * t:
        raise MissionError(f"'ramp_time' {ramp} s is more than half of 'time' {t} s "
                           '(two ramps must fit)', entry)
    if typ == EntryType.STRAIGHT:
        rev = d.get('reverse', False)
        if not isinstance(rev, bool):
            raise MissionError(f"'reverse' must be true or false, got {rev!r}", entry)
        return StraightSegment(label=label, distance=_number(d, 'distance', entry, True),
                               time=t, max_speed=vmax, ramp_time=ramp, reverse=rev,
                               profile=_profile(d, entry))
    # pivot
    if ('angle' in d) == ('angle_deg' in d):
        raise MissionError("give exactly one of 'angle' [rad] or 'angle_deg' [deg]", entry)
    if 'angle' in d:
        mag = _number(d, 'angle', entry, True)
    else:
        mag = math.radians(_number(d, 'angle_deg', entry, True))
    if mag > 2 * math.pi + 1e-12:
        raise MissionError(f'angle magnitude {math.degrees(mag):.1f} deg exceeds 360 deg', entry)
    direction = d.get('direction')
    if direction not in ('ccw', 'cw'):
        raise MissionError(f"'direction' must be 'ccw' or 'cw', got {direction!r}", entry)
    sw = _number(d, 'switch_time', entry)
    return PivotSegment(label=label, angle=mag if direction == 'ccw' else -mag, time=t,
                        max_speed=vmax, ramp_time=ramp, switch_time=sw,
                        profile=_profile(d, entry))


def parse_mission(doc: Any, source: str = '<text>') -> Mission:
    """Build a :class:`Mission` from the parsed YAML document (a mapping)."""
    if not isinstance(doc, Mapping):
        raise MissionError(f'a mission must be a mapping at the top level, got '
                           f'{type(doc).__name__}', source)
    _check_keys(doc, _TOP_KEYS, 'mission')
    name = doc.get('name')
    if not isinstance(name, str) or not name.strip():
        raise MissionError(f"'name' must be a non-empty string, got {name!r}", 'mission')
    desc = doc.get('description', '') or ''
    if not isinstance(desc, str):
        raise MissionError("'description' must be a string", 'mission')
    duration = _number(doc, 'duration', 'mission')
    profile = _profile(doc, 'mission') or ProfileKind.SINE
    lim = doc.get('limits') or {}
    if not isinstance(lim, Mapping):
        raise MissionError('must be a mapping', 'limits')
    _check_keys(lim, {f.name for f in fields(MissionLimits)}, 'limits')
    for k, v in lim.items():
        if not _is_number(v):
            raise MissionError(f"'{k}' must be a number, got {v!r}", 'limits')
    limits = MissionLimits(**{k: float(v) for k, v in lim.items()})
    segs = doc.get('segments')
    if not isinstance(segs, list) or not segs:
        raise MissionError("'segments' must be a non-empty list", 'mission')
    segments = tuple(_parse_segment(i, s) for i, s in enumerate(segs))
    return Mission(name=name.strip(), segments=segments, description=desc, duration=duration,
                   limits=limits, source=source, profile=profile)


def load_mission(path_or_text: str) -> Mission:
    """
    Load a mission from a YAML file path or from YAML text.

    Text is anything with a newline or a ':' that is not an existing file. Raises
    :class:`MissionError`.
    """
    if not isinstance(path_or_text, str) or not path_or_text.strip():
        raise MissionError('empty mission: give a file path or YAML text')
    text, source = None, '<text>'
    looks_like_path = '\n' not in path_or_text and (
        path_or_text.endswith(('.yaml', '.yml')) or os.path.sep in path_or_text)
    if os.path.isfile(path_or_text):
        source = path_or_text
        try:
            with open(path_or_text, 'r', encoding='utf-8') as fh:
                text = fh.read()
        except (OSError, UnicodeDecodeError) as exc:
            raise MissionError(f'cannot read mission file: {exc}', path_or_text) from exc
    elif looks_like_path:
        raise MissionError('mission file not found', path_or_text)
    else:
        text = path_or_text
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MissionError(f'not valid YAML: {exc}', source) from exc
    return parse_mission(doc, source)


def mission_to_yaml(mission: Mission) -> str:
    """YAML text that :func:`load_mission` reads back into an equal mission."""
    segs = []
    for s in mission.segments:
        d: dict = {'type': s.type.value, 'label': s.label}
        if isinstance(s, StraightSegment):
            d['distance'] = s.distance
            if s.reverse:
                d['reverse'] = True
        elif isinstance(s, PivotSegment):
            d['angle'] = abs(s.angle)
            d['direction'] = s.direction
            if s.switch_time is not None:
                d['switch_time'] = s.switch_time
        for k in ('time', 'max_speed', 'ramp_time'):
            v = getattr(s, k, None)
            if v is not None:
                d[k] = v
        if getattr(s, 'profile', None) is not None:
            d['profile'] = s.profile.value
        segs.append(d)
    doc: dict = {'name': mission.name}
    if mission.description:
        doc['description'] = mission.description
    if mission.duration is not None:
        doc['duration'] = mission.duration
    if mission.profile != ProfileKind.SINE:
        doc['profile'] = mission.profile.value
    lim = {f.name: getattr(mission.limits, f.name) for f in fields(MissionLimits)
           if getattr(mission.limits, f.name) != f.default}
    if lim:
        doc['limits'] = lim
    doc['segments'] = segs
    return yaml.safe_dump(doc, sort_keys=False)


def one_pivot_mission(angle: float, max_speed: float = 0.6, time: float | None = None,
                      name: str = 'pivot') -> str:
    """
    Return the YAML text of a mission that only turns by ``angle`` [rad] (+ = counter-clockwise).

    It is what the pivot sequencer's `pivot` action sends to `follow_mission`.
    """
    if not (_is_number(angle) and math.isfinite(angle)) or angle == 0:
        raise MissionError(f'pivot angle must be a finite non-zero number, got {angle!r}',
                           'pivot')
    seg: dict = {'type': 'pivot', 'label': 'pivot', 'angle': abs(float(angle)),
                 'direction': 'ccw' if angle > 0 else 'cw'}
    if time is not None:
        seg['time'] = float(time)
    else:
        seg['max_speed'] = float(max_speed)
    return yaml.safe_dump({'name': name, 'segments': [seg]}, sort_keys=False)


def default_missions_dir() -> str:
    """config/missions of the source tree (else the installed share)."""
    here = os.path.dirname(os.path.realpath(__file__))      # src/scvt_core/scvt_core/planning
    cand = os.path.normpath(os.path.join(here, '..', '..', '..', '..', 'config', 'missions'))
    if os.path.isdir(cand):
        return cand
    try:
        from ament_index_python.packages import get_package_share_directory
        return os.path.join(get_package_share_directory('scvt_core'), 'config', 'missions')
    except Exception:  # noqa: BLE001 - no ament index
        return cand

"""Physical parameters of MOSTS, loaded from the one parameter file (config/mosts.yaml).

Pure Python (no rclpy). The file is a ROS 2 parameter file whose wildcard section
``/**: ros__parameters:`` holds nested groups (``scvt``, ``motor``, ``vehicle``,
``pivot``); nodes receive the same values as dotted ROS parameters
(``scvt.sphere_radius`` ...), the cores receive them as frozen dataclasses.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

import yaml

__all__ = [
    'ScvtParams', 'MotorParams', 'VehicleParams', 'PivotParams', 'MostsParams',
    'ParameterError', 'default_config_path', 'load_parameters', 'flatten', 'from_flat',
]


class ParameterError(ValueError):
    """A parameter file or value is invalid; the message names the parameter."""


def _positive(name, v):
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise ParameterError(f'{name} must be a finite number > 0, got {v!r}')


def _nonneg(name, v):
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
        raise ParameterError(f'{name} must be a finite number >= 0, got {v!r}')


def _finite(name, v):
    if not (isinstance(v, (int, float)) and math.isfinite(v)):
        raise ParameterError(f'{name} must be a finite number, got {v!r}')


@dataclass(frozen=True)
class ScvtParams:
    sphere_radius: float = 0.030
    sphere_inertia: float = 3.20e-4
    variator_mass: float = 0.12
    variator_inertia: float = 1.2e-5
    actuator_inertia: float = 1.0e-6
    eccentric_distance: float = 0.010
    input_contact_radius: float = 0.020
    output_contact_radius: float = 0.020
    normal_force: float = 981.0
    mu_static: float = 0.10
    mu_kinetic: float = 0.035
    stribeck_velocity: float = 0.01
    youngs_modulus: float = 206.0e9
    variator_angle_min: float = -1.1345
    variator_angle_max: float = 1.1345
    shifting_force_max: float = 5.0
    variator_rate_max: float = 6.0

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == 'variator_angle_min':
                _finite('scvt.' + f.name, v)
            else:
                _positive('scvt.' + f.name, v)
        if not self.variator_angle_min < 0 < self.variator_angle_max < math.pi / 2:
            raise ParameterError(
                'scvt.variator_angle_min < 0 < scvt.variator_angle_max < pi/2 required, got '
                f'{self.variator_angle_min}, {self.variator_angle_max}')
        if self.mu_kinetic > self.mu_static:
            raise ParameterError('scvt.mu_kinetic must not exceed scvt.mu_static')


@dataclass(frozen=True)
class MotorParams:
    torque_constant: float = 0.0164
    back_emf_constant: float = 0.0164
    armature_resistance: float = 0.1174
    armature_inductance: float = 1.0e-4
    rated_voltage: float = 12.0
    equivalent_inertia: float = 0.01
    friction_torque: float = 0.0
    rotor_inertia: float = 1.42e-5

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            (_nonneg if f.name == 'friction_torque' else _positive)('motor.' + f.name, v)


@dataclass(frozen=True)
class VehicleParams:
    mass: float = 50.0
    wheel_radius: float = 0.080
    track_width: float = 0.40
    wheel_gear_ratio: float = 4.0
    load_torque: float = 2.5215
    rolling_resistance: float = 0.015
    road_grade: float = 0.0
    gravity: float = 9.81
    yaw_inertia: float = 1.69

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == 'road_grade':
                _finite('vehicle.road_grade', v)
                if abs(v) >= math.pi / 2:
                    raise ParameterError('vehicle.road_grade must be within (-pi/2, pi/2)')
            elif f.name in ('load_torque', 'rolling_resistance'):
                _nonneg('vehicle.' + f.name, v)
            else:
                _positive('vehicle.' + f.name, v)


@dataclass(frozen=True)
class PivotParams:
    switch_time: float = 2.0
    running_current: float = 0.6
    stall_current: float = 3.0
    current_limit: float = 1.5

    def __post_init__(self):
        for f in fields(self):
            _positive('pivot.' + f.name, getattr(self, f.name))
        if not self.running_current < self.current_limit < self.stall_current:
            raise ParameterError(
                'pivot.running_current < pivot.current_limit < pivot.stall_current required')


_GROUPS = {'scvt': ScvtParams, 'motor': MotorParams, 'vehicle': VehicleParams,
           'pivot': PivotParams}


@dataclass(frozen=True)
class MostsParams:
    scvt: ScvtParams = field(default_factory=ScvtParams)
    motor: MotorParams = field(default_factory=MotorParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    pivot: PivotParams = field(default_factory=PivotParams)

    def replace(self, **groups: Mapping[str, Any]) -> 'MostsParams':
        """Copy with some values changed: ``p.replace(motor={'rated_voltage': 11.0})``."""
        kw = {}
        for g, changes in groups.items():
            if g not in _GROUPS:
                raise ParameterError(f'unknown parameter group {g!r}')
            kw[g] = dataclasses.replace(getattr(self, g), **dict(changes))
        return dataclasses.replace(self, **kw)


def default_config_path() -> str:
    """config/mosts.yaml: $MOSTS_CONFIG, else the source tree, else the installed share."""
    env = os.environ.get('MOSTS_CONFIG')
    if env:
        return env
    here = os.path.dirname(os.path.realpath(__file__))
    for cand in (os.path.join(here, '..', '..', '..', 'config', 'mosts.yaml'),):
        if os.path.isfile(cand):
            return os.path.normpath(cand)
    try:
        from ament_index_python.packages import get_package_share_directory
        return os.path.join(get_package_share_directory('scvt_core'), 'config', 'mosts.yaml')
    except Exception:  # noqa: BLE001 - no ament index: fall back to defaults' location
        return os.path.normpath(os.path.join(here, '..', '..', '..', 'config', 'mosts.yaml'))


def flatten(params: MostsParams) -> dict:
    """Dotted names -> values, the form ROS parameters take (``scvt.sphere_radius``)."""
    out = {}
    for g in _GROUPS:
        for k, v in dataclasses.asdict(getattr(params, g)).items():
            out[f'{g}.{k}'] = float(v)
    return out


def from_flat(values: Mapping[str, Any], base: MostsParams | None = None) -> MostsParams:
    """Build from dotted names (e.g. a node's parameters); unknown names are refused."""
    base = base or MostsParams()
    groups: dict = {}
    for name, v in values.items():
        g, _, k = name.partition('.')
        if g not in _GROUPS or k not in {f.name for f in fields(_GROUPS[g])}:
            raise ParameterError(f'unknown physical parameter {name!r}')
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ParameterError(f'{name} must be a number, got {v!r}')
        groups.setdefault(g, {})[k] = float(v)
    return base.replace(**groups) if groups else base


def load_parameters(path: str | None = None) -> MostsParams:
    """Read the physical parameters from a ROS 2 parameter file (default config/mosts.yaml)."""
    path = path or default_config_path()
    try:
        with open(path, 'r', encoding='utf-8') as fh:
            doc = yaml.safe_load(fh)
    except OSError as exc:
        raise ParameterError(f'cannot read parameter file {path}: {exc.strerror}') from exc
    except yaml.YAMLError as exc:
        raise ParameterError(f'parameter file {path} is not valid YAML: {exc}') from exc
    if not isinstance(doc, dict):
        raise ParameterError(f'parameter file {path}: expected a mapping at the top level')
    section = None
    for key in ('/**', '**'):
        if isinstance(doc.get(key), dict):
            section = doc[key].get('ros__parameters')
    if not isinstance(section, dict):
        raise ParameterError(f"parameter file {path}: no '/**: ros__parameters:' section")
    flat = {}
    for g, values in section.items():
        if g not in _GROUPS:
            continue  # other wildcard parameters (use_sim_time, ...) are not physical
        if not isinstance(values, dict):
            raise ParameterError(f'parameter file {path}: {g} must be a mapping')
        for k, v in values.items():
            flat[f'{g}.{k}'] = v
    try:
        return from_flat(flat)
    except ParameterError as exc:
        raise ParameterError(f'parameter file {path}: {exc}') from exc

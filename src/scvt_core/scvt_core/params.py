"""
Physical parameters of MOSTS: declared here once, valued in config/mosts.yaml.

Pure Python (no rclpy). Each parameter is declared once, as a field of a frozen dataclass
with its unit, range and meaning (:data:`SPEC`); its value lives in one place, the
parameter file ``config/mosts.yaml``, with the source or reasoning of each choice. The
file is a ROS 2 parameter file whose wildcard section ``/**: ros__parameters:`` holds the
groups ``scvt``, ``motor``, ``vehicle``, ``pivot``: every node takes it with
``--params-file`` and declares the same dotted names (``scvt.sphere_radius`` ...) from
:func:`parameter_spec`; the cores get the values as :class:`MostsParams`
(:func:`load_parameters`).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
import functools
import math
import os
from typing import Any, Mapping, NamedTuple

import yaml

__all__ = [
    'ScvtParams', 'MotorParams', 'VehicleParams', 'PivotParams', 'MostsParams',
    'ParameterError', 'ParameterSpec', 'default_config_path', 'load_parameters', 'flatten',
    'from_flat', 'from_node_values', 'parameter_section', 'parameter_spec', 'GROUPS',
]

_INF = math.inf


class ParameterError(ValueError):
    """A parameter file or value is invalid; the message names the parameter."""


def _p(unit: str, doc: str, lo: float = 0.0, hi: float = _INF, closed: bool = False):
    """
    Return a field of a parameter group with its unit, meaning and range.

    ``closed``: ``lo`` is allowed (>=), else excluded (>); ``hi`` is always excluded unless
    infinite.
    """
    return field(metadata={'unit': unit, 'doc': doc, 'range': (lo, hi), 'closed': closed})


def _check_group(obj, group: str) -> None:
    for f in fields(obj):
        v = getattr(obj, f.name)
        lo, hi = f.metadata['range']
        name = f'{group}.{f.name}'
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f'{name} must be a finite number, got {v!r}')
        low_ok = v >= lo if f.metadata['closed'] else v > lo
        if not (low_ok and v < hi):
            op = '>=' if f.metadata['closed'] else '>'
            top = '' if hi == _INF else f' and < {hi:g}'
            raise ParameterError(f'{name} must be {op} {lo:g}{top} [{f.metadata["unit"]}], '
                                 f'got {v!r}')


@dataclass(frozen=True)
class ScvtParams:
    sphere_radius: float = _p('m', 'R, sphere radius')
    sphere_inertia: float = _p('kg m^2', 'I_s, sphere inertia')
    variator_mass: float = _p('kg', 'm, variator mass')
    variator_inertia: float = _p('kg m^2', 'I_v, variator inertia')
    actuator_inertia: float = _p('kg m^2', 'I_a, shifting-actuator shaft and rod inertia')
    eccentric_distance: float = _p('m', 'eps, actuator shaft to variator centre')
    input_contact_radius: float = _p('m', 'r_i, input-disc contact radius')
    output_contact_radius: float = _p('m', 'r_o, output-disc contact radius')
    normal_force: float = _p('N', 'N = P, normal force of each contact spring')
    mu_static: float = _p('-', 'mu_s, static friction of the traction limit T_max = r mu_s N')
    spin_mu_static: float = _p('-', 'mu_s of the spin-moment law (eq. 4 at rest)')
    mu_kinetic: float = _p('-', 'mu_k of the spin-moment law (eq. 4), the spinning patches')
    stribeck_velocity: float = _p('m/s', 'V_str of the spin-moment law (eq. 4)')
    slip_mu_kinetic: float = _p('-', 'kinetic friction a slipping contact transmits')
    slip_stribeck_velocity: float = _p('m/s', 'Stribeck velocity of a slipping contact')
    youngs_modulus: float = _p('Pa', 'E, elastic modulus of sphere and discs (Hertz)')
    variator_angle_min: float = _p('rad', 'lower end of the variator range', -math.pi / 2, 0.0)
    variator_angle_max: float = _p('rad', 'upper end of the variator range', 0.0, math.pi / 2)
    shifting_force_max: float = _p('N', '|F_s| limit of the shifting actuator')
    variator_rate_max: float = _p('rad/s', '|theta_dot| limit of the shifting actuator')

    def __post_init__(self):
        _check_group(self, 'scvt')
        if self.mu_kinetic > self.spin_mu_static:
            raise ParameterError('scvt.mu_kinetic must not exceed scvt.spin_mu_static')
        if self.slip_mu_kinetic > self.mu_static:
            raise ParameterError('scvt.slip_mu_kinetic must not exceed scvt.mu_static')


@dataclass(frozen=True)
class MotorParams:
    torque_constant: float = _p('Nm/A', 'K_t')
    back_emf_constant: float = _p('V s/rad', 'K_b')
    armature_resistance: float = _p('ohm', 'R_a')
    armature_inductance: float = _p('H', 'L_a')
    rated_voltage: float = _p('V', 'supply voltage held at the armature')
    equivalent_inertia: float = _p('kg m^2', 'J_eq at the motor shaft (motor + S-CVT input)')
    friction_torque: float = _p('Nm', 'bearing and brush friction at the input shaft (losses)',
                                closed=True)
    rotor_inertia: float = _p('kg m^2', 'rotor inertia of each differential-drive motor')

    def __post_init__(self):
        _check_group(self, 'motor')


@dataclass(frozen=True)
class VehicleParams:
    mass: float = _p('kg', 'vehicle and payload')
    wheel_radius: float = _p('m', 'r_w')
    track_width: float = _p('m', 'b, distance between the wheels')
    wheel_gear_ratio: float = _p('-', 'G, output-shaft speed / wheel speed')
    load_torque: float = _p('Nm', 'load at the wheels, both together, opposing motion',
                            closed=True)
    rolling_resistance: float = _p('-', 'rolling-resistance coefficient (load model rolling)',
                                   closed=True)
    road_grade: float = _p('rad', 'road grade', -math.pi / 2, math.pi / 2)
    gravity: float = _p('m/s^2', 'g')
    yaw_inertia: float = _p('kg m^2', 'I_z about the centre')

    def __post_init__(self):
        _check_group(self, 'vehicle')


@dataclass(frozen=True)
class PivotParams:
    switch_time: float = _p('s', 'swing of the pivot switch, end stop to end stop')
    running_current: float = _p('A', 'switch-motor current while it swings')
    stall_current: float = _p('A', 'switch-motor current against an end stop')
    current_limit: float = _p('A', 'preset current limit that detects the end stop')

    def __post_init__(self):
        _check_group(self, 'pivot')
        if not self.running_current < self.current_limit < self.stall_current:
            raise ParameterError(
                'pivot.running_current < pivot.current_limit < pivot.stall_current required')


GROUPS = {'scvt': ScvtParams, 'motor': MotorParams, 'vehicle': VehicleParams,
          'pivot': PivotParams}


@dataclass(frozen=True)
class MostsParams:
    scvt: ScvtParams
    motor: MotorParams
    vehicle: VehicleParams
    pivot: PivotParams

    @classmethod
    def default(cls) -> 'MostsParams':
        """Return the values of config/mosts.yaml (:func:`load_parameters`)."""
        return load_parameters()

    def replace(self, **groups: Mapping[str, Any]) -> 'MostsParams':
        """
        Return a copy with some values changed.

        Example: ``p.replace(motor={'rated_voltage': 11.0})``.
        """
        kw = {}
        for g, changes in groups.items():
            if g not in GROUPS:
                raise ParameterError(f'unknown parameter group {g!r}')
            try:
                kw[g] = dataclasses.replace(getattr(self, g), **dict(changes))
            except TypeError as exc:
                raise ParameterError(f'{g}: {exc}') from exc
        return dataclasses.replace(self, **kw)


class ParameterSpec(NamedTuple):
    """One physical parameter as a node declares it."""

    name: str            # dotted: 'scvt.sphere_radius'
    default: float       # from config/mosts.yaml
    description: str     # meaning [unit]
    range: tuple         # noqa: A003 - API field: (lo, hi), finite ends for the ROS descriptor


def parameter_spec(params: 'MostsParams | None' = None) -> list:
    """
    Return every physical parameter with its default, description and range.

    The default is ``params``'s, else config/mosts.yaml's. This is what each node declares
    (``scvt_ros.parameters``).
    """
    params = params or load_parameters()
    out = []
    for g, cls in GROUPS.items():
        for f in fields(cls):
            lo, hi = f.metadata['range']
            out.append(ParameterSpec(
                f'{g}.{f.name}', float(getattr(getattr(params, g), f.name)),
                f"{f.metadata['doc']} [{f.metadata['unit']}] (config/mosts.yaml)",
                (lo, 1.0e12 if hi == _INF else hi)))
    return out


def default_config_path() -> str:
    """
    Return the path of config/mosts.yaml.

    $MOSTS_CONFIG, else the source tree, else the installed share of scvt_core.
    """
    env = os.environ.get('MOSTS_CONFIG')
    if env:
        return env
    here = os.path.dirname(os.path.realpath(__file__))
    source = os.path.normpath(os.path.join(here, '..', '..', '..', 'config', 'mosts.yaml'))
    if os.path.isfile(source):
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return os.path.join(get_package_share_directory('scvt_core'), 'config', 'mosts.yaml')
    except (ImportError, LookupError, ValueError):
        return source


def flatten(params: MostsParams) -> dict:
    """Dotted names -> values, the form ROS parameters take (``scvt.sphere_radius``)."""
    out = {}
    for g in GROUPS:
        for k, v in dataclasses.asdict(getattr(params, g)).items():
            out[f'{g}.{k}'] = float(v)
    return out


def from_flat(values: Mapping[str, Any], base: MostsParams | None = None) -> MostsParams:
    """
    Build from dotted names (e.g. a node's parameters), over ``base`` for the names not given.

    ``base`` defaults to the file's values; unknown names are refused.
    """
    groups: dict = {}
    for name, v in values.items():
        g, _, k = name.partition('.')
        if g not in GROUPS or k not in {f.name for f in fields(GROUPS[g])}:
            raise ParameterError(f'unknown physical parameter {name!r}')
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ParameterError(f'{name} must be a number, got {v!r}')
        groups.setdefault(g, {})[k] = float(v)
    complete = all(len(groups.get(g, ())) == len(fields(cls)) for g, cls in GROUPS.items())
    if complete and base is None:
        return MostsParams(**{g: cls(**groups[g]) for g, cls in GROUPS.items()})
    base = base or load_parameters()
    return base.replace(**groups) if groups else base


def from_node_values(values: Mapping[str, Any]) -> MostsParams:
    """Build from a node's parameter values: the dotted physical ones, the node's own left out."""
    return from_flat({n: v for n, v in values.items() if n.split('.')[0] in GROUPS})


def load_parameters(path: str | None = None) -> MostsParams:
    """Load the physical parameters of a ROS 2 parameter file (default config/mosts.yaml)."""
    return _load(os.path.realpath(path or default_config_path()))


def parameter_section(path: str, node: str = '/**') -> dict:
    """
    Return the ``ros__parameters`` of ``node`` in a ROS 2 parameter file.

    ``node`` is '/**' (also spelt '**') or a node name (also spelt '/<name>'). A file that
    cannot be read, is not YAML or has no such section raises ParameterError naming it.
    """
    try:
        with open(path, 'r', encoding='utf-8') as fh:
            doc = yaml.safe_load(fh)
    except OSError as exc:
        raise ParameterError(f'cannot read parameter file {path}: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ParameterError(f'parameter file {path} is not valid YAML: {exc}') from None
    if not isinstance(doc, dict):
        raise ParameterError(f'parameter file {path}: expected a mapping at the top level')
    section = None
    for key in ((node, node.lstrip('/')) if node == '/**' else (node, '/' + node)):
        if isinstance(doc.get(key), dict):
            section = doc[key].get('ros__parameters')
            break
    if not isinstance(section, dict):
        raise ParameterError(f"parameter file {path}: no '{node}: ros__parameters:' section")
    return section


@functools.lru_cache(maxsize=8)
def _load(path: str) -> MostsParams:
    section = parameter_section(path)
    groups = {}
    for g, cls in GROUPS.items():
        values = section.get(g)
        if not isinstance(values, dict):
            raise ParameterError(f'parameter file {path}: group {g} missing or not a mapping')
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - names)
        missing = sorted(names - set(values))
        if unknown or missing:
            raise ParameterError(f'parameter file {path}: {g}: ' + '; '.join(
                x for x in (f'unknown {unknown}' if unknown else '',
                            f'missing {missing}' if missing else '') if x))
        for k, v in values.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ParameterError(f'parameter file {path}: {g}.{k} must be a number, '
                                     f'got {v!r}')
        try:
            groups[g] = cls(**{k: float(v) for k, v in values.items()})
        except ParameterError as exc:
            raise ParameterError(f'parameter file {path}: {exc}') from exc
    return MostsParams(**groups)

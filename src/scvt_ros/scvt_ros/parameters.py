"""
Declaring a node's parameters from one table, with ranges, choices and a reason for every refusal.

The physical parameters come from their one declaration, scvt_core.params.parameter_spec (values
from config/mosts.yaml).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable, Mapping

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)

from scvt_core import params as mosts_params

__all__ = ['Param', 'descriptor', 'declare', 'declare_physical', 'check', 'watch']


@dataclass(frozen=True)
class Param:
    """
    One node parameter: its default, its meaning, and its range or choices.

    Either a numeric (lo, hi) range or the string choices. ``read_only``: fixed at start.
    """

    default: Any
    description: str
    range: tuple | None = None  # noqa: A003 (a field of the Param API, not the builtin)
    choices: tuple | None = None
    read_only: bool = False


def descriptor(name: str, p: Param) -> ParameterDescriptor:
    d = ParameterDescriptor(name=name, description=p.description, read_only=p.read_only)
    v = p.default
    if isinstance(v, bool):
        d.type = ParameterType.PARAMETER_BOOL
    elif isinstance(v, float):
        d.type = ParameterType.PARAMETER_DOUBLE
        if p.range is not None:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(p.range[0]), to_value=float(p.range[1]), step=0.0)]
    elif isinstance(v, int):
        d.type = ParameterType.PARAMETER_INTEGER
        if p.range is not None:
            d.integer_range = [IntegerRange(from_value=int(p.range[0]),
                                            to_value=int(p.range[1]), step=1)]
    elif isinstance(v, (list, tuple)):
        d.type = ParameterType.PARAMETER_STRING_ARRAY
    else:
        d.type = ParameterType.PARAMETER_STRING
        if p.choices:
            d.additional_constraints = 'one of: ' + ', '.join(p.choices)
    return d


def check(table: Mapping[str, Param], values: Mapping[str, Any]) -> str | None:
    """
    Return the reason a set of values is refused, or None.

    Refused are values not finite, out of range, or not one of the choices.
    """
    for name, p in table.items():
        if name not in values:
            continue
        x = values[name]
        if isinstance(p.default, bool):
            if not isinstance(x, bool):
                return f'{name} must be true or false, got {x!r}'
        elif isinstance(p.default, (int, float)):
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                return f'{name} must be a finite number, got {x!r}'
            if p.range is not None and not p.range[0] <= x <= p.range[1]:
                return f'{name} must be within [{p.range[0]:g}, {p.range[1]:g}], got {x:g}'
        elif isinstance(p.default, str) and p.choices and x not in p.choices:
            return f'{name} must be one of {", ".join(p.choices)}, got {x!r}'
    return None


def declare(node, table: Mapping[str, Param]) -> dict:
    """Declare every parameter of ``table``; the values, or ValueError(reason)."""
    for name, p in table.items():
        node.declare_parameter(name, p.default, descriptor(name, p))
    values = {name: node.get_parameter(name).value for name in table}
    reason = check(table, values)
    if reason:
        raise ValueError(f'invalid parameters: {reason}')
    return values


def declare_physical(node) -> dict:
    """
    Declare the physical parameters; return the table, for :func:`watch` and ``values``.

    Dotted names, the ranges of their declaration, defaults from config/mosts.yaml.
    """
    table = {s.name: Param(s.default, s.description, s.range)
             for s in mosts_params.parameter_spec()}
    declare(node, table)
    return table


def watch(node, table: Mapping[str, Param],
          apply: Callable[[dict], str | None]) -> None:
    """
    Refuse or take parameter changes.

    The new values (all of ``table``, changes merged) are checked, then ``apply(values)`` builds
    from them and returns a reason to refuse, or None.
    """
    def on_set(changes):
        values = {name: node.get_parameter(name).value for name in table}
        for c in changes:
            if c.name in values:
                values[c.name] = c.value
        reason = check(table, values) or apply(values)
        if reason:
            node.get_logger().warning(f'parameter change refused: {reason}')
        return SetParametersResult(successful=not reason, reason=reason or '')
    node.add_on_set_parameters_callback(on_set)


def declare_and_watch(node, table: Mapping[str, Param], apply: Callable[[dict], str | None],
                      first: Callable[[dict], str | None] | None = None) -> dict:
    """
    Declare the physical parameters and ``table``, build from them, and take later changes.

    ``first`` (or ``apply``) builds from the start values and returns a reason to refuse
    them, which raises ValueError: the node does not start. ``apply`` then takes every
    change (:func:`watch`). Return the physical parameters' table merged with ``table``.
    """
    whole = {**declare_physical(node), **table}
    declare(node, table)
    reason = (first or apply)({name: node.get_parameter(name).value for name in whole})
    if reason:
        raise ValueError(f'invalid parameters: {reason}')
    watch(node, whole, apply)
    return whole

"""ROS parameter descriptors for the nodes of this workspace (one definition).

Used by shift_controller, pivot_sequencer, variator_planner and mosts_sim's plant.
"""
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType)


def descriptor(name, default, description, rng=None) -> ParameterDescriptor:
    d = ParameterDescriptor(name=name, description=description)
    if isinstance(default, bool):
        d.type = ParameterType.PARAMETER_BOOL
    elif isinstance(default, float):
        d.type = ParameterType.PARAMETER_DOUBLE
        if rng is not None:
            d.floating_point_range = [FloatingPointRange(from_value=float(rng[0]),
                                                         to_value=float(rng[1]), step=0.0)]
    elif isinstance(default, int):
        d.type = ParameterType.PARAMETER_INTEGER
        if rng is not None:
            d.integer_range = [IntegerRange(from_value=int(rng[0]), to_value=int(rng[1]),
                                            step=1)]
    else:
        d.type = ParameterType.PARAMETER_STRING
    return d

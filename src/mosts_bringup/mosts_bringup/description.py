"""
The robot description (URDF) of MOSTS, made from the physical parameters.

Pure Python (no rclpy). The dimensions come from config/mosts.yaml (wheel radius, track
width; the paper's 260 mm body radius and 500 mm height), so the description cannot
drift from what the plant, the driver and the planner use. The joints are named as in
joint_states (scvt_core.interfaces.JOINT_NAMES): the input shaft and the two wheels
are continuous joints, the variator a revolute joint over its mechanical range; the
casters are fixed. The launch file hands the text to robot_state_publisher.

    robot_description [--params config/mosts.yaml] > mosts.urdf
"""
from __future__ import annotations

import argparse
import sys

from scvt_core import interfaces as graph
from scvt_core.params import load_parameters, MostsParams, ParameterError

__all__ = ['urdf', 'BODY_RADIUS', 'BODY_HEIGHT', 'main']

BODY_RADIUS = 0.26          # [m], paper §5.2
BODY_HEIGHT = 0.50          # [m], paper §5.2
_CASTER_RADIUS = 0.025      # [m], chosen


def _inertial(mass: float, ixx: float, iyy: float, izz: float) -> str:
    return (f'<inertial><mass value="{mass:g}"/><inertia ixx="{ixx:.6g}" ixy="0" ixz="0" '
            f'iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/></inertial>')


def urdf(params: MostsParams | None = None) -> str:
    """Return the URDF text of MOSTS for these physical parameters."""
    p = params or load_parameters()
    vp, sp = p.vehicle, p.scvt
    r, half = vp.wheel_radius, 0.5 * vp.track_width
    input_joint, left_joint, right_joint, variator_joint = graph.JOINT_NAMES
    base = graph.BASE_FRAME
    body_z = 0.5 * BODY_HEIGHT
    caster_z = _CASTER_RADIUS - r                     # the caster touches the ground too
    m = vp.mass
    body_i = (m * (3 * BODY_RADIUS ** 2 + BODY_HEIGHT ** 2) / 12, vp.yaw_inertia)
    wheel = (f'<visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="{r:g}" '
             f'length="0.03"/></geometry></visual><collision><origin rpy="1.5708 0 0"/>'
             f'<geometry><cylinder radius="{r:g}" length="0.03"/></geometry></collision>'
             + _inertial(0.5, 1e-3, 2e-3, 1e-3))
    parts = [
        '<?xml version="1.0"?>',
        '<robot name="mosts">',
        f'  <link name="{base}"/>',
        '  <link name="body_link"><visual><geometry>'
        f'<cylinder radius="{BODY_RADIUS:g}" length="{BODY_HEIGHT:g}"/></geometry></visual>'
        f'<collision><geometry><cylinder radius="{BODY_RADIUS:g}" '
        f'length="{BODY_HEIGHT:g}"/></geometry></collision>'
        + _inertial(m, body_i[0], body_i[0], body_i[1]) + '</link>',
        f'  <joint name="body_joint" type="fixed"><parent link="{base}"/>'
        f'<child link="body_link"/><origin xyz="0 0 {body_z - r:g}"/></joint>',
    ]
    for side, joint, y in (('left', left_joint, half), ('right', right_joint, -half)):
        parts += [f'  <link name="{side}_wheel_link">{wheel}</link>',
                  f'  <joint name="{joint}" type="continuous"><parent link="{base}"/>'
                  f'<child link="{side}_wheel_link"/><origin xyz="0 {y:g} 0"/>'
                  '<axis xyz="0 1 0"/></joint>']
    for name, x in (('front_caster', 0.8 * BODY_RADIUS), ('rear_caster', -0.8 * BODY_RADIUS)):
        parts += [f'  <link name="{name}_link"><visual><geometry><sphere '
                  f'radius="{_CASTER_RADIUS:g}"/></geometry></visual>'
                  + _inertial(0.05, 1e-5, 1e-5, 1e-5) + '</link>',
                  f'  <joint name="{name}_joint" type="fixed"><parent link="{base}"/>'
                  f'<child link="{name}_link"/><origin xyz="{x:g} 0 {caster_z:g}"/></joint>']
    sphere_z = body_z - r
    parts += [
        '  <link name="sphere_link"><visual><geometry><sphere '
        f'radius="{sp.sphere_radius:g}"/></geometry></visual>'
        + _inertial(0.888, sp.sphere_inertia, sp.sphere_inertia, sp.sphere_inertia) + '</link>',
        f'  <joint name="{input_joint}" type="continuous"><parent link="{base}"/>'
        f'<child link="sphere_link"/><origin xyz="0 0 {sphere_z:g}"/><axis xyz="1 0 0"/>'
        '</joint>',
        '  <link name="variator_link">'
        + _inertial(sp.variator_mass, sp.variator_inertia, sp.variator_inertia,
                    sp.variator_inertia) + '</link>',
        f'  <joint name="{variator_joint}" type="revolute"><parent link="{base}"/>'
        f'<child link="variator_link"/><origin xyz="0 0 {sphere_z:g}"/><axis xyz="0 0 1"/>'
        f'<limit lower="{sp.variator_angle_min:g}" upper="{sp.variator_angle_max:g}" '
        f'effort="{sp.shifting_force_max:g}" velocity="{sp.variator_rate_max:g}"/></joint>',
        '</robot>',
    ]
    return '\n'.join(parts) + '\n'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog='robot_description',
                                 description=__doc__.strip().splitlines()[0])
    ap.add_argument('--params', default=None, help='parameter file (default config/mosts.yaml)')
    a = ap.parse_args(argv)
    try:
        sys.stdout.write(urdf(load_parameters(a.params)))
    except ParameterError as exc:
        print(f'robot_description: {exc}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""
The hardware-interface topics, published from samples.

One implementation for the simulated plant and the hardware driver (docs/interfaces.md, the
HW rows).

A hardware interface turns its state into ``scvt_core.hardware.HardwareSample`` values
and hands each to :meth:`HardwarePublisher.publish`: the fast topics (scvt/state,
motor/state) go out for every sample handed over, the slow ones (odom, joint_states,
/tf, pivot_switch/state) as ``scvt_core.hardware.TelemetrySchedule`` says.
:meth:`HardwarePublisher.observe` feeds a sample to the schedule without the fast
topics (the plant's intermediate integration steps).
"""
from __future__ import annotations

import math

from builtin_interfaces.msg import Time as TimeMsg
from nav_msgs.msg import Odometry
from scvt_core import interfaces as graph
from scvt_core.hardware import HardwareSample, TelemetrySchedule
from scvt_msgs.msg import MotorState, PivotSwitchState, ScvtState
from sensor_msgs.msg import JointState

from .qos import of

try:
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
except ImportError:          # no tf2_msgs in this environment: no /tf (make setup builds it)
    TFMessage = None

__all__ = ['HardwarePublisher', 'stamp_msg', 'HARDWARE_PARAMETERS']

# the frame parameters of both hardware interfaces (one name for both)
HARDWARE_PARAMETERS = ('base_frame_id', 'odom_frame_id', 'publish_tf')


def stamp_msg(t: float) -> TimeMsg:
    """builtin_interfaces/Time of ``t`` seconds (>= 0)."""
    ns = max(0, int(round(t * 1e9)))
    return TimeMsg(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class HardwarePublisher:
    """
    Publishers of the hardware-interface topics on ``node`` (created from the graph contract).

    ``create``: the node creates them itself (a lifecycle node passes its
    ``create_lifecycle_publisher``).
    """

    def __init__(self, node, base_frame_id: str = graph.BASE_FRAME,
                 odom_frame_id: str = graph.ODOM_FRAME, publish_tf: bool = True,
                 create=None, slow_period: float = 1.0 / graph.SLOW_RATE):
        create = create or node.create_publisher
        self.base_frame_id, self.odom_frame_id = base_frame_id, odom_frame_id
        self.schedule = TelemetrySchedule(slow_period)
        self._scvt = create(ScvtState, graph.SCVT_STATE.name, of(graph.SCVT_STATE))
        self._motor = create(MotorState, graph.MOTOR_STATE.name, of(graph.MOTOR_STATE))
        self._pivot = create(PivotSwitchState, graph.PIVOT_SWITCH_STATE.name,
                             of(graph.PIVOT_SWITCH_STATE))
        self._joints = create(JointState, graph.JOINT_STATES.name, of(graph.JOINT_STATES))
        self._odom = create(Odometry, graph.ODOM.name, of(graph.ODOM))
        self._tf = (create(TFMessage, graph.TF.name, of(graph.TF))
                    if publish_tf and TFMessage is not None else None)
        self.publishers = [p for p in (self._scvt, self._motor, self._pivot, self._joints,
                                       self._odom, self._tf) if p is not None]
        self._scvt_msg, self._motor_msg = ScvtState(), MotorState()
        self._scvt_msg.header.frame_id = base_frame_id
        self._motor_msg.header.frame_id = base_frame_id
        self.fast_published = 0

    @property
    def tf_enabled(self) -> bool:
        return self._tf is not None

    def observe(self, s: HardwareSample) -> None:
        """Publish the slow topics this sample is due for (no scvt/state, motor/state)."""
        self.publish_slow(s, self.schedule.observe(s))

    def due(self, stamp: float, mode: int, motor_on: bool, direction: int,
            end_stop: bool) -> tuple | None:
        """
        Return what :meth:`observe` would publish for a sample with these fields, or None.

        With None no sample needs building (:meth:`publish_slow` takes the answer).
        """
        decision = self.schedule.decide(stamp, mode, motor_on, direction, end_stop)
        return decision if decision[0] or decision[1] else None

    def publish_slow(self, s: HardwareSample, decision: tuple) -> None:
        """Publish the slow topics of a sample, as :meth:`due` or the schedule decided."""
        slow, pivot, end_stop = decision
        if pivot or slow:
            self._publish_slow(s, slow, pivot, end_stop)

    def publish(self, s: HardwareSample) -> None:
        """Publish scvt/state and motor/state of this sample, and the slow topics it is due for."""
        self.publish_fast(s)
        self.observe(s)

    def publish_fast(self, s: HardwareSample) -> None:
        """Publish scvt/state and motor/state of this sample only."""
        stamp = stamp_msg(s.stamp)
        a = self._scvt_msg
        a.header.stamp = stamp
        a.variator_angle = s.variator_angle
        a.variator_velocity = s.variator_velocity
        a.input_speed = s.input_speed
        a.left_output_speed = s.left_output_speed
        a.right_output_speed = s.right_output_speed
        a.input_force = s.input_force
        a.output_force = s.output_force
        a.slip = s.slip
        a.traction_margin = s.traction_margin
        self._scvt.publish(a)
        b = self._motor_msg
        b.header.stamp = stamp
        b.armature_voltage = s.armature_voltage
        b.armature_current = s.armature_current
        b.speed = s.input_speed
        self._motor.publish(b)
        self.fast_published += 1

    def _publish_slow(self, s: HardwareSample, slow: bool, pivot: bool,
                      end_stop: bool) -> None:
        stamp = stamp_msg(s.stamp)
        if pivot:
            p = PivotSwitchState()
            p.header.stamp = stamp
            p.header.frame_id = self.base_frame_id
            p.mode = int(s.pivot_mode)
            p.motor_on = bool(s.pivot_motor_on)
            p.motor_direction = int(s.pivot_direction) if s.pivot_motor_on else 0
            p.motor_current = float(s.pivot_current)
            p.end_stop = end_stop
            self._pivot.publish(p)
        if not slow:
            return
        j = JointState()
        j.header.stamp = stamp
        j.name = list(graph.JOINT_NAMES)
        j.position = [s.input_angle, s.left_wheel_angle, s.right_wheel_angle,
                      s.variator_angle]
        j.velocity = [s.input_speed, s.left_wheel_speed, s.right_wheel_speed,
                      s.variator_velocity]
        self._joints.publish(j)
        qz, qw = math.sin(0.5 * s.yaw), math.cos(0.5 * s.yaw)
        o = Odometry()
        o.header.stamp = stamp
        o.header.frame_id = self.odom_frame_id
        o.child_frame_id = self.base_frame_id
        o.pose.pose.position.x = s.x
        o.pose.pose.position.y = s.y
        o.pose.pose.orientation.z = qz
        o.pose.pose.orientation.w = qw
        o.pose.covariance = graph.ODOM_POSE_COVARIANCE
        o.twist.twist.linear.x = s.linear_velocity
        o.twist.twist.angular.z = s.yaw_rate
        o.twist.covariance = graph.ODOM_TWIST_COVARIANCE
        self._odom.publish(o)
        if self._tf is not None:
            t = TransformStamped()
            t.header.stamp = stamp
            t.header.frame_id = self.odom_frame_id
            t.child_frame_id = self.base_frame_id
            t.transform.translation.x = s.x
            t.transform.translation.y = s.y
            t.transform.rotation.z = qz
            t.transform.rotation.w = qw
            self._tf.publish(TFMessage(transforms=[t]))

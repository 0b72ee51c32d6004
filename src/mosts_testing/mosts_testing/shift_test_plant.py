#!/usr/bin/env python3
"""Test-only plant process: integrates eq. 3 (scvt_core.model) in real time and
publishes scvt/state and motor/state at ``--rate``; subscribes scvt/shift_command.

Not the project's plant (that is mosts_sim); a minimal stand-in so the shift controller
can be tested across processes over DDS. The shifting actuator: MODE_FORCE applies F_s,
MODE_HOLD locks θ (θ̇ = 0); HOLD also after 200 ms without a command and at start.

Time: real time by default (a 1 kHz steady timer integrates up to the wall clock, at
most 50 ms per tick). ``--lockstep``: one 1 ms step per received command stamped after the
last published state (the state is published after each step, and at 100 Hz while no
command comes), so CPU starvation on a
loaded machine slows the closed loop down instead of letting the unstable open loop run
with a stale force; stamps are then the simulated time.

``--track-paper``: the plant also publishes the paper's tracking reference (MODE_TRACK,
θ_d = (π/3) sin(π t/2 + φ)) on scvt/shift_reference after every step, its clock t
starting at the first FORCE command (before that θ_d(0)); ``--trace FILE`` writes
(t, θ, θ_d, mode) after every step (not the keep-alive re-publications) to FILE (CSV)
at exit. Reference and plant share one
process and one simulated clock, so process stalls cannot skew them.

Forces: ``--forces state`` publishes the constant F_i, F_o (``--fi``, ``--fo``) in
ScvtState; ``--forces estimate`` publishes NaN there (like hardware) and a motor current
and output-shaft speeds from which scvt_core.estimator.ForceEstimator (ideal motor,
no friction) recovers exactly the F_i, F_o the plant integrates with.
"""
import argparse
import math
import sys

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from builtin_interfaces.msg import Time

from scvt_core import model, vehicle
from scvt_core.params import load_parameters
from scvt_core.control import paper_reference
from scvt_msgs.msg import MotorState, ScvtState, ShiftCommand, ShiftReference

STEP = 1e-3


class TestPlant(Node):
    def __init__(self, a):
        super().__init__('shift_test_plant')
        self.p = load_parameters()
        sp = self.p.scvt
        self.theta, self.theta_dot = a.theta0, 0.0
        self.motor_speed = a.motor_speed
        self.mode = ShiftCommand.MODE_HOLD
        self.fs = 0.0
        self.forces_mode = a.forces
        self.fi = a.fi
        if a.forces == 'estimate':
            # output shafts at a fixed speed: the estimator's F_o is the reflected load
            self.out_speed = a.output_speed
            t_out = -vehicle.load_torque(self.out_speed / self.p.vehicle.wheel_gear_ratio,
                                         self.p.vehicle) / self.p.vehicle.wheel_gear_ratio
            self.fo = t_out / sp.output_contact_radius
            self.current = self.fi * sp.input_contact_radius / self.p.motor.torque_constant
        else:
            self.fo = a.fo
            self.out_speed = model.speed_ratio(self.theta, sp) * self.motor_speed
            self.current = 0.0
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.last_cmd = None
        self.t_sim = 0.0
        self.start = self.steady.now().nanoseconds * 1e-9
        self.state_pub = self.create_publisher(ScvtState, 'scvt/state', qos_profile_sensor_data)
        self.motor_pub = self.create_publisher(MotorState, 'motor/state',
                                               qos_profile_sensor_data)
        self.create_subscription(ShiftCommand, 'scvt/shift_command', self.on_cmd,
                                 QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.track_paper = a.track_paper
        self.track_start = None
        self.trace_path = a.trace
        self.trace = []
        self.phi = model.equilibrium_angle(self.fi, self.fo)
        self.ref_pub = self.create_publisher(
            ShiftReference, 'scvt/shift_reference',
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.lockstep = a.lockstep
        self.stamp_lag = a.stamp_lag
        self.last_publish = 0.0
        self.last_publish_ros = 0
        if self.lockstep:
            self.create_timer(0.01, self.keepalive, clock=self.steady)
        else:
            self.create_timer(1.0 / a.rate, self.tick, clock=self.steady)
        self.get_logger().info(f'test plant up: theta0={self.theta} F_i={self.fi} F_o={self.fo}')

    def now(self):
        return self.steady.now().nanoseconds * 1e-9

    def on_cmd(self, msg):
        self.last_cmd = self.now()
        if msg.mode == ShiftCommand.MODE_FORCE and math.isfinite(msg.shifting_force):
            self.mode, self.fs = msg.mode, msg.shifting_force
        else:
            self.mode, self.fs = ShiftCommand.MODE_HOLD, 0.0
        if self.track_paper and self.track_start is None and \
                msg.mode == ShiftCommand.MODE_FORCE:
            self.track_start = self.t_sim
        if self.lockstep:
            # step only for commands stamped after our last state went out: commands
            # that queued up while this process was stalled were computed from an old
            # state and would each be taken as a 1 ms step (time that never passed here)
            stamp = msg.header.stamp.sec * 1000000000 + msg.header.stamp.nanosec
            if stamp >= self.last_publish_ros:
                self.step(STEP)
                self.publish()

    def keepalive(self):
        if self.now() - self.last_publish > 0.009:
            if self.last_cmd is None or self.now() - self.last_cmd > 0.2:
                self.mode = ShiftCommand.MODE_HOLD
            self.publish(record=False)

    def tick(self):
        now = self.now()
        if self.last_cmd is None or now - self.last_cmd > 0.2:
            self.mode = ShiftCommand.MODE_HOLD
        target = now - self.start
        n = 0
        while self.t_sim + STEP <= target and n < 50:   # catch up, at most 50 ms per tick
            self.step(STEP)
            n += 1
        if n == 50:
            self.t_sim = target
        self.publish()

    def publish(self, record=True):
        self.last_publish = self.now()
        self.last_publish_ros = self.get_clock().now().nanoseconds
        if self.lockstep:
            t = self.t_sim + 1.0   # simulated time (offset: stamp 0 means 'unstamped')
            ns = int(round(t * 1e9))
        else:
            ns = self.get_clock().now().nanoseconds - int(round(self.stamp_lag * 1e9))
        stamp = Time(sec=ns // 1000000000, nanosec=ns % 1000000000)
        s = ScvtState()
        s.header.stamp = stamp
        s.header.frame_id = 'base_link'
        s.variator_angle, s.variator_velocity = self.theta, self.theta_dot
        s.input_speed = self.motor_speed
        s.left_output_speed = s.right_output_speed = self.out_speed
        if self.forces_mode == 'state':
            s.input_force, s.output_force = self.fi, self.fo
        else:
            s.input_force = s.output_force = math.nan
        tc = model.traction_check(self.fi, self.fo, self.p.scvt)
        s.slip, s.traction_margin = tc.slips, tc.margin
        self.state_pub.publish(s)
        m = MotorState()
        m.header.stamp = stamp
        m.armature_voltage = 12.0
        m.armature_current = self.current
        m.speed = self.motor_speed
        self.motor_pub.publish(m)
        if self.track_paper:
            tr = 0.0 if self.track_start is None else self.t_sim - self.track_start
            r = ShiftReference()
            r.header.stamp = stamp
            r.mode = ShiftReference.MODE_TRACK
            r.variator_angle, r.variator_velocity, r.variator_acceleration = \
                paper_reference(tr, self.phi)
            self.ref_pub.publish(r)
            if record and self.trace_path and self.track_start is not None:
                self.trace.append((tr, self.theta, r.variator_angle, self.mode))

    def write_trace(self):
        if self.trace_path:
            with open(self.trace_path, 'w') as fh:
                fh.write('t,theta,theta_d,mode\n')
                for row in self.trace:
                    fh.write('%.6f,%.9f,%.9f,%d\n' % row)

    def step(self, h):
        self.t_sim += h
        if self.mode == ShiftCommand.MODE_HOLD:
            self.theta_dot = 0.0
            return
        p, fs, fi, fo = self.p.scvt, self.fs, self.fi, self.fo

        def acc(th):
            return model.shift_dynamics(th, 0.0, fs, fi, fo, p)[0]
        th, v = self.theta, self.theta_dot
        a1 = acc(th)
        a2 = acc(th + 0.5 * h * v)
        v2 = v + 0.5 * h * a1
        a3 = acc(th + 0.5 * h * v2)
        v3 = v + 0.5 * h * a2
        a4 = acc(th + h * v3)
        v4 = v + h * a3
        self.theta = th + h / 6.0 * (v + 2 * v2 + 2 * v3 + v4)
        self.theta_dot = v + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
        if not p.variator_angle_min <= self.theta <= p.variator_angle_max:   # end stops
            self.theta = min(max(self.theta, p.variator_angle_min), p.variator_angle_max)
            self.theta_dot = 0.0


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--theta0', type=float, default=0.3)
    ap.add_argument('--fi', type=float, default=1.0)
    ap.add_argument('--fo', type=float, default=1.0)
    ap.add_argument('--forces', choices=('state', 'estimate'), default='state')
    ap.add_argument('--motor-speed', type=float, default=700.0)
    ap.add_argument('--output-speed', type=float, default=40.0)
    ap.add_argument('--rate', type=float, default=1000.0)
    ap.add_argument('--lockstep', action='store_true')
    ap.add_argument('--track-paper', action='store_true')
    ap.add_argument('--stamp-lag', type=float, default=0.0,
                    help='real-time mode: stamp every state this much in the past [s] '
                         '(a feed that arrives late)')
    ap.add_argument('--trace', default='')
    a, ros_args = ap.parse_known_args(argv)
    rclpy.init(args=[sys.argv[0]] + ros_args)
    node = TestPlant(a)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.write_trace()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    main()

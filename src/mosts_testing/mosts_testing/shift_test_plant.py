#!/usr/bin/env python3
"""
Test-only plant process: integrates eq. 3 (scvt_core.model, RK4 at 1 ms).

It publishes scvt/state and motor/state and subscribes scvt/shift_command. Run as
``python -m mosts_testing.shift_test_plant [options] [--ros-args ...]``.

Not the project's plant (that is mosts_sim); a minimal stand-in so the shift controller
can be tested across processes over DDS, with the forces, stamps and timing the test
chooses. The shifting actuator: MODE_FORCE applies F_s, MODE_HOLD locks θ (θ̇ = 0);
HOLD also at start and after 200 ms without a command. The variator stops at its
mechanical range.

Time. Real time by default: a steady timer at ``--rate`` (the contract's 250 Hz)
integrates up to the wall clock (at most 50 ms per tick) and publishes the state,
stamped with the node clock (``--stamp-lag``: that much in the past, a feed that
arrives late). ``--lockstep``: the plant advances one ``--period`` (4 ms) for each
command that answers the newest state (the controller stamps its command with the
stamp of the state it answers) and then publishes the next state, so a starved
process slows the closed loop down instead of letting the unstable open loop run on a
stale force. Without such a command for 10 ms it publishes the same state again with a
new stamp (a lost state does not end the exchange). Lockstep stamps are the node clock
at publication, or with ``--sim-stamps`` the simulated time + 1 s (another clock than
the controller's).

``--track-paper``: the plant also publishes the paper's tracking reference (MODE_TRACK,
θ_d = (π/3) sin(π t/2 + φ)) on scvt/shift_reference just before each state, its clock t
starting at the first FORCE command (before that θ_d(0)); ``--trace FILE`` writes
(t, θ, θ_d, mode, the state's stamp) after every step to FILE (CSV) at SIGINT or
SIGTERM. Reference and plant share one process and one simulated clock, so process
stalls cannot skew them.

Forces: ``--forces state`` publishes the constant F_i, F_o (``--fi``, ``--fo``) in
ScvtState; ``--forces estimate`` publishes NaN there (like hardware) and a motor current
and output-shaft speeds from which scvt_core's ForceEstimator (ideal motor, no friction,
the 'measured' method) recovers the F_i, F_o the plant integrates with.
"""
import argparse
import math
import sys

from builtin_interfaces.msg import Time
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from scvt_core import interfaces as graph
from scvt_core import model, vehicle
from scvt_core.control import paper_reference
from scvt_core.params import load_parameters
from scvt_msgs.msg import MotorState, ScvtState, ShiftCommand, ShiftReference
from scvt_ros.qos import publisher, subscription
from scvt_ros.spin import run_node

STEP = 1e-3                 # RK4 step [s]
KEEPALIVE = 0.01            # lockstep: the state is sent again after this long [s]
COMMAND_TIMEOUT = 0.2       # HOLD without a command this long [s]
SIM_STAMP_OFFSET = 1.0      # --sim-stamps: stamp = simulated time + this (0 is 'unstamped')


def _time_msg(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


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
        self.phi = model.equilibrium_angle(self.fi, self.fo)
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.start = self.now()
        self.last_cmd = None             # steady time of the last command
        self.t_sim = 0.0
        self.lockstep, self.sim_stamps = a.lockstep, a.sim_stamps
        self.period = a.period
        self.log_every = a.log_every
        self.stamp_lag = a.stamp_lag
        self.track_paper, self.track_start = a.track_paper, None
        self.trace_path, self.trace = a.trace, []
        self.last_stamp = None           # (sec, nanosec) of the newest state published
        self.last_publish = -math.inf    # its steady time
        self.steps = 0
        self.state_pub = publisher(self, ScvtState, graph.SCVT_STATE)
        self.motor_pub = publisher(self, MotorState, graph.MOTOR_STATE)
        self.ref_pub = publisher(self, ShiftReference, graph.SHIFT_REFERENCE)
        subscription(self, ShiftCommand, graph.SHIFT_COMMAND, self.on_cmd)
        if self.lockstep:
            self.create_timer(KEEPALIVE / 2, self.keepalive, clock=self.steady)
        else:
            self.create_timer(1.0 / a.rate, self.tick, clock=self.steady)
        self.get_logger().info(f'test plant up: theta0={self.theta} F_i={self.fi} '
                               f'F_o={self.fo} ({"lockstep" if self.lockstep else "real time"})')

    def now(self) -> float:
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
        if self.lockstep and (msg.header.stamp.sec, msg.header.stamp.nanosec) == \
                self.last_stamp:
            # the answer to the newest state: one period, then the next state. Other
            # commands (answers to older states, the controller's watchdog steps) only
            # set the actuator.
            for _ in range(max(1, round(self.period / STEP))):
                self.step(STEP)
            self.steps += 1
            if self.log_every and self.steps % self.log_every == 0:
                self.get_logger().info(f'lockstep period {self.steps}')
            self.publish()

    def keepalive(self):
        if self.now() - self.last_publish > KEEPALIVE:
            if self.last_cmd is None or self.now() - self.last_cmd > COMMAND_TIMEOUT:
                self.mode = ShiftCommand.MODE_HOLD
            self.publish(record=False)

    def tick(self):
        now = self.now()
        if self.last_cmd is None or now - self.last_cmd > COMMAND_TIMEOUT:
            self.mode = ShiftCommand.MODE_HOLD
        target = now - self.start
        n = 0
        while self.t_sim + STEP <= target and n < 50:   # catch up, at most 50 ms per tick
            self.step(STEP)
            n += 1
        if n == 50:
            self.t_sim = target
        self.publish()

    def stamp(self) -> Time:
        if self.lockstep and self.sim_stamps:
            return _time_msg(int(round((self.t_sim + SIM_STAMP_OFFSET) * 1e9)))
        ns = self.get_clock().now().nanoseconds
        if not self.lockstep:
            ns -= int(round(self.stamp_lag * 1e9))
        return _time_msg(ns)

    def publish(self, record=True):
        stamp = self.stamp()
        if self.lockstep and self.sim_stamps and \
                (stamp.sec, stamp.nanosec) == self.last_stamp:
            # the same state again: a stamp of its own, a nanosecond on
            stamp = _time_msg(stamp.sec * 1_000_000_000 + stamp.nanosec + 1)
        self.last_stamp = (stamp.sec, stamp.nanosec)
        self.last_publish = self.now()
        if self.track_paper:
            # before the state: the controller steps on the state with this reference
            tr = 0.0 if self.track_start is None else self.t_sim - self.track_start
            r = ShiftReference()
            r.header.stamp = stamp
            r.mode = ShiftReference.MODE_TRACK
            r.variator_angle, r.variator_velocity, r.variator_acceleration = \
                paper_reference(tr, self.phi)
            self.ref_pub.publish(r)
            if record and self.trace_path and self.track_start is not None:
                self.trace.append((tr, self.theta, r.variator_angle, self.mode,
                                   stamp.sec + stamp.nanosec * 1e-9))
        s = ScvtState()
        s.header.stamp = stamp
        s.header.frame_id = graph.BASE_FRAME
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

    def safe_stop(self):
        """At SIGINT / SIGTERM (scvt_ros.spin.run_node): the trace goes to its file."""
        self.get_logger().info(f'test plant: {self.steps} lockstep periods')
        self.write_trace()

    def write_trace(self):
        if self.trace_path:
            with open(self.trace_path, 'w') as fh:
                fh.write('t,theta,theta_d,mode,stamp\n')
                for row in self.trace:
                    fh.write('%.6f,%.9f,%.9f,%d,%.9f\n' % row)

    def step(self, h):
        self.t_sim += h
        if self.mode == ShiftCommand.MODE_HOLD:
            self.theta_dot = 0.0
            return
        p, fs, fi, fo = self.p.scvt, self.fs, self.fi, self.fo

        def acc(th, thd):
            return model.shift_dynamics(th, thd, fs, fi, fo, p)[0]
        th, v = self.theta, self.theta_dot
        a1 = acc(th, v)
        v2 = v + 0.5 * h * a1
        a2 = acc(th + 0.5 * h * v, v2)
        v3 = v + 0.5 * h * a2
        a3 = acc(th + 0.5 * h * v2, v3)
        v4 = v + h * a3
        a4 = acc(th + h * v3, v4)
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
    ap.add_argument('--rate', type=float, default=graph.CONTROL_RATE,
                    help='real time: state rate [Hz]')
    ap.add_argument('--lockstep', action='store_true')
    ap.add_argument('--period', type=float, default=1.0 / graph.CONTROL_RATE,
                    help='lockstep: simulated time per answered state [s]')
    ap.add_argument('--log-every', type=int, default=0,
                    help="lockstep: log 'lockstep period N' every this many periods")
    ap.add_argument('--sim-stamps', action='store_true',
                    help='lockstep: stamps are the simulated time (another clock)')
    ap.add_argument('--track-paper', action='store_true')
    ap.add_argument('--stamp-lag', type=float, default=0.0,
                    help='real time: stamp every state this much in the past [s] '
                         '(a feed that arrives late)')
    ap.add_argument('--trace', default='')
    a, ros_args = ap.parse_known_args(sys.argv[1:] if argv is None else argv)
    return run_node(lambda: TestPlant(a), 'shift_test_plant', [sys.argv[0]] + ros_args)


if __name__ == '__main__':
    sys.exit(main())

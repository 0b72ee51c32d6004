"""
The graph contract: every topic, service and action of the MOSTS graph.

Each comes with its type, QoS and rate. Pure data (no rclpy): the nodes build their
publishers and subscriptions from it (``scvt_ros.qos``), the recorder takes its topic list
from it, and ``docs/interfaces.md`` is checked against it.

Names are relative, so the whole graph can be pushed into a namespace. A name owned by
one node (its status, its services) is private to it: the owner uses ``~/<name>``, every
other node ``<owner>/<name>`` (:attr:`Topic.name`).

Rates. The shift loop runs at :data:`CONTROL_RATE`, chosen from the loop's dynamics
(docs/architecture.md, "The shift-loop rate"): the closed-loop poles sit at -10 rad/s
(case A), the open-loop saddle of eq. 14 at up to about 56 rad/s in the paper mission,
and 250 Hz keeps the fastest of them at |lambda| T <= 0.23 while costing a quarter of
what 1 kHz costs in the graph. The hardware interface publishes its state at that rate,
and the slow telemetry (odometry, joint states, TF, the pivot switch) at
:data:`SLOW_RATE`.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ['QoS', 'SENSOR', 'RELIABLE', 'LATCHED', 'Topic', 'Service', 'Action',
           'CONTROL_RATE', 'REFERENCE_RATE', 'SLOW_RATE', 'PIVOT_COMMAND_RATE', 'TOPICS',
           'SERVICES', 'ACTIONS', 'HARDWARE_PUBLISHED', 'HARDWARE_SUBSCRIBED',
           'recorded_topics', 'JOINT_NAMES', 'BASE_FRAME', 'ODOM_FRAME', 'topic',
           'ODOM_POSE_COVARIANCE', 'ODOM_TWIST_COVARIANCE', 'SHIFT_COMMAND_TIMEOUT',
           'PIVOT_COMMAND_TIMEOUT']

# the shift loop and the hardware interface's state [Hz]
CONTROL_RATE = 250.0
# the variator planner's reference while a mission runs [Hz]
REFERENCE_RATE = 100.0
# odom, joint_states, /tf, pivot_switch/state (also at each change) [Hz]
SLOW_RATE = 50.0
# pivot_switch/command re-sent while a swing runs [Hz]
PIVOT_COMMAND_RATE = 20.0

# The hardware interface's watchdogs: HOLD when no shift command came for
# SHIFT_COMMAND_TIMEOUT, the switch motor off without a pivot command for
# PIVOT_COMMAND_TIMEOUT [s]. Open loop the variator runs off fast (the saddle at up to
# 56 rad/s; from neutral with the wheels at rest it moves 0.026 rad in 20 ms and 0.5 rad
# in 100 ms under a 0.44 N holding force), so the shift watchdog is 6 control periods:
# a controller that dies leaves the variator within about 0.04 rad. A watchdog tripped by
# a late command only holds until the next one. The pivot watchdog spans 4 periods of
# PIVOT_COMMAND_RATE.
SHIFT_COMMAND_TIMEOUT = 0.025
PIVOT_COMMAND_TIMEOUT = 0.2

# REP 105 frames, and the joints of joint_states (and of the robot description)
BASE_FRAME = 'base_link'
ODOM_FRAME = 'odom'
JOINT_NAMES = ('input_shaft_joint', 'left_wheel_joint', 'right_wheel_joint',
               'variator_joint')

# Odometry covariances (row-major 6x6, x y z roll pitch yaw). Wheel odometry of a
# planar robot: x, y and yaw grow with the distance driven and are not bounded, so the
# pose's diagonal carries a fixed, honest uncertainty of 0.05 m and 0.05 rad (the HIL
# runs end within 0.1 m and 1 deg of the simulation over the 20 m mission); z, roll
# and pitch are not measured (1e6: "do not use"). Twist: 0.01 m/s and 0.02 rad/s
# (one encoder count per telemetry period at the wheel, 2048 counts per turn).
ODOM_POSE_COVARIANCE = tuple(
    {0: 0.05 ** 2, 7: 0.05 ** 2, 14: 1e6, 21: 1e6, 28: 1e6, 35: 0.05 ** 2}.get(i, 0.0)
    for i in range(36))
ODOM_TWIST_COVARIANCE = tuple(
    {0: 0.01 ** 2, 7: 1e6, 14: 1e6, 21: 1e6, 28: 1e6, 35: 0.02 ** 2}.get(i, 0.0)
    for i in range(36))


@dataclass(frozen=True)
class QoS:
    """
    A QoS profile as data.

    ``reliability`` 'reliable' | 'best_effort', ``durability`` 'volatile' |
    'transient_local', keep-last ``depth``.
    """

    reliability: str
    durability: str = 'volatile'
    depth: int = 10

    def __post_init__(self):
        if self.reliability not in ('reliable', 'best_effort'):
            raise ValueError(f'reliability must be reliable or best_effort: {self.reliability!r}')
        if self.durability not in ('volatile', 'transient_local'):
            raise ValueError('durability must be volatile or transient_local: '
                             f'{self.durability!r}')
        if not (isinstance(self.depth, int) and self.depth >= 1):
            raise ValueError(f'depth must be an integer >= 1: {self.depth!r}')


# rclpy's qos_profile_sensor_data (best effort, keep last 5)
SENSOR = QoS('best_effort', 'volatile', 5)
RELIABLE = QoS('reliable', 'volatile', 10)
# the last message is kept for late joiners
LATCHED = QoS('reliable', 'transient_local', 1)


@dataclass(frozen=True)
class Topic:
    """One topic. ``owner`` set: the name is private to that node (``~/<base>`` there)."""

    base: str
    type: str  # noqa: A003 - public API field (the interface type), read across the graph
    qos: QoS
    rate: str
    publisher: str
    subscribers: tuple = ()
    owner: str = ''
    recorded: bool = True
    contents: str = ''

    @property
    def name(self) -> str:
        """Return the name every node but the owner uses (relative, or absolute with '/')."""
        return f'{self.owner}/{self.base}' if self.owner else self.base

    @property
    def own_name(self) -> str:
        """Return the name the owner uses."""
        return f'~/{self.base}' if self.owner else self.base


@dataclass(frozen=True)
class Service:
    base: str
    type: str  # noqa: A003 - public API field (the interface type), read across the graph
    owner: str
    purpose: str

    @property
    def name(self) -> str:
        return f'{self.owner}/{self.base}'

    @property
    def own_name(self) -> str:
        return f'~/{self.base}'


@dataclass(frozen=True)
class Action:
    name: str
    type: str  # noqa: A003 - public API field (the interface type), read across the graph
    server: str
    clients: tuple


_HW = 'hardware interface'
_CTRL = f'{CONTROL_RATE:g} Hz'
_SLOW = f'{SLOW_RATE:g} Hz'

SCVT_STATE = Topic('scvt/state', 'scvt_msgs/msg/ScvtState', SENSOR, _CTRL, _HW,
                   ('shift_controller', 'variator_planner', 'pivot_sequencer', 'recorder'),
                   contents='theta, theta_dot, input and output shaft speeds, F_i and F_o '
                   '(NaN on hardware), slip, traction margin')
MOTOR_STATE = Topic('motor/state', 'scvt_msgs/msg/MotorState', SENSOR, _CTRL, _HW,
                    ('shift_controller', 'variator_planner', 'recorder'),
                    contents='armature voltage and current, motor speed')
PIVOT_SWITCH_STATE = Topic('pivot_switch/state', 'scvt_msgs/msg/PivotSwitchState', SENSOR,
                           f'{_SLOW} and at each change', _HW,
                           ('shift_controller', 'pivot_sequencer', 'recorder'),
                           contents='switch mode, motor on and direction, current, end stop')
JOINT_STATES = Topic('joint_states', 'sensor_msgs/msg/JointState', SENSOR, _SLOW, _HW,
                     ('variator_planner', 'robot_state_publisher', 'recorder'),
                     contents='the joints of JOINT_NAMES: position [rad] (shafts unwrapped), '
                     'velocity [rad/s]')
ODOM = Topic('odom', 'nav_msgs/msg/Odometry', RELIABLE, _SLOW, _HW,
             ('pivot_sequencer', 'recorder'),
             contents='odom -> base_link from the wheel speeds, with the covariances below')
TF = Topic('/tf', 'tf2_msgs/msg/TFMessage', RELIABLE, _SLOW, _HW, ('recorder',),
           contents='odom -> base_link (publish_tf)')
SHIFT_COMMAND = Topic('scvt/shift_command', 'scvt_msgs/msg/ShiftCommand', RELIABLE,
                      f'{_CTRL} (one per state)', 'shift_controller', (_HW, 'recorder'),
                      contents='F_s [N] or HOLD, stamped with the state it answers')
PIVOT_SWITCH_COMMAND = Topic('pivot_switch/command', 'scvt_msgs/msg/PivotSwitchCommand',
                             RELIABLE, f'{PIVOT_COMMAND_RATE:g} Hz while swinging, and at each '
                             'change', 'pivot_sequencer', (_HW, 'recorder'),
                             contents='switch motor direction: to pivot, to drive, off')
SHIFT_REFERENCE = Topic('scvt/shift_reference', 'scvt_msgs/msg/ShiftReference', RELIABLE,
                        f'{REFERENCE_RATE:g} Hz while planning', 'variator_planner',
                        ('shift_controller', 'recorder'),
                        contents='theta_d and its two derivatives, regulate or track')
CONTROLLER_STATUS = Topic('status', 'scvt_msgs/msg/ShiftControllerStatus', SENSOR,
                          f'{_SLOW} and at each change of state', 'shift_controller',
                          ('variator_planner', 'recorder'), owner='shift_controller',
                          contents='state, tracking error, effort, saturation, phi')
MISSION_STATE = Topic('mission/state', 'scvt_msgs/msg/MissionState', LATCHED,
                      '10 Hz and at each change', 'variator_planner', ('recorder', 'user'),
                      contents='segment index, type and label, progress, distance, elapsed')
SEQUENCER_STATE = Topic('state', 'scvt_msgs/msg/PivotState', LATCHED,
                        '10 Hz and at each change', 'pivot_sequencer',
                        ('variator_planner', 'recorder'), owner='pivot_sequencer',
                        contents='named state of the switch sequence, detail')
# geometry_msgs/msg/TwistStamped instead with the planner's cmd_vel_stamped (Nav2 Jazzy)
CMD_VEL = Topic('cmd_vel', 'geometry_msgs/msg/Twist', RELIABLE, 'user', 'user (teleop, Nav2)',
                ('variator_planner',),
                contents='linear.x drives straight, angular.z turns on the spot')
DIAGNOSTICS = Topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', RELIABLE, '1 Hz',
                    'every node', ('recorder', 'rqt_robot_monitor'),
                    contents='link, loop and staleness status of each node')
CLOCK = Topic('/clock', 'rosgraph_msgs/msg/Clock', RELIABLE, 'every plant tick',
              'plant (publish_clock)', ('every node with use_sim_time',), recorded=False,
              contents='the simulated time (simulation with use_sim_time only)')

TOPICS = (SCVT_STATE, MOTOR_STATE, PIVOT_SWITCH_STATE, JOINT_STATES, ODOM, TF, SHIFT_COMMAND,
          PIVOT_SWITCH_COMMAND, SHIFT_REFERENCE, CONTROLLER_STATUS, MISSION_STATE,
          SEQUENCER_STATE, CMD_VEL, DIAGNOSTICS, CLOCK)

# what plant and driver publish and take: one hardware-interface contract
HARDWARE_PUBLISHED = (SCVT_STATE, MOTOR_STATE, PIVOT_SWITCH_STATE, JOINT_STATES, ODOM, TF)
HARDWARE_SUBSCRIBED = (SHIFT_COMMAND, PIVOT_SWITCH_COMMAND)

SERVICES = (
    Service('hold', 'std_srvs/srv/SetBool', 'shift_controller', 'force HOLD (true) / release'),
    Service('reset', 'std_srvs/srv/Trigger', 'plant', 'reset to the initial state'),
    Service('pause', 'std_srvs/srv/SetBool', 'plant', 'pause (true) / resume the simulation'),
    Service('set_state', 'scvt_msgs/srv/SetPlantState', 'plant',
            'set theta, theta_dot, motor speed and pose'),
)

ACTIONS = (
    Action('follow_mission', 'scvt_msgs/action/FollowMission', 'variator_planner',
           ('user', 'pivot_sequencer')),
    Action('switch_mode', 'scvt_msgs/action/SwitchMode', 'pivot_sequencer',
           ('variator_planner',)),
    Action('pivot', 'scvt_msgs/action/Pivot', 'pivot_sequencer', ('user',)),
)


def topic(name: str) -> Topic:
    """Return the topic of the contract with that name (as others see it)."""
    for t in TOPICS:
        if t.name == name:
            return t
    raise KeyError(f'no topic {name!r} in the graph contract')


def recorded_topics() -> list:
    """Return the recorder's default topic list: every recorded topic, as others name it."""
    return [t.name for t in TOPICS if t.recorded]

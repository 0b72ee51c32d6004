"""
Test rig of the MissionRunner tests.

A fake clock, a motor feed, simple drives and a scripted pivot sequencer (the states the
runner sees, by time since a request).
"""
import math

from scvt_core.params import load_parameters
from scvt_core.planning import MissionRunner, Mode, RunnerConfig, SegmentType
from scvt_core.sequencer import SeqState

PARAMS = load_parameters()
G = PARAMS.vehicle.wheel_gear_ratio

# pure feed-forward, settled at once: the plan alone, no wheel measurement needed
FEED_FORWARD = {'position_gain': 0.0, 'switch_speed': math.inf, 'heading_tolerance': None,
                'closing_integral_gain': 0.0, 'max_position_error': math.inf,
                'stop_accel': None}


class RunnerRig:

    def __init__(self, plan, omega=731.0, **config):
        self.r = MissionRunner(plan, RunnerConfig(**{**FEED_FORWARD, **config}))
        self.now = 0.0
        self.omega = omega
        self.feed = True
        self.sequencer = None
        self.r.observe_motor_speed(self.now, omega)
        self.r.start(self.now)
        self.outs = []

    def tick(self, n=1, dt=1e-3, on_switch=None):
        o = None
        for _ in range(n):
            self.now += dt
            if self.feed:
                self.r.observe_motor_speed(self.now, self.omega)
            o = self.r.step(self.now)
            if o.switch_request:
                if self.sequencer is not None:
                    self.sequencer.request(self.now, o.switch_request)
                if on_switch:
                    on_switch(self, o)
            if self.sequencer is not None:
                self.sequencer.step(self.now)
                self.r.observe_sequencer(self.now, self.sequencer.state, self.sequencer.detail)
            self.outs.append(o)
            if o.finished:
                break
        return o

    def requests(self):
        return [o.switch_request for o in self.outs if o.switch_request]


def ok(rig, o):
    rig.r.switch_result(o.segment_index, True, 'ok')


class ScriptedSequencer:
    """
    Pivot sequencer that follows a fixed script of states after each request.

    A request reaches it `delay` s after it is sent (the first `drop` ones never do); then
    STOPPING for `stop` s, SWITCHING_TO_* for `swing` s, then the target state (or `end`, with
    `end_detail`). A request for the state it is in changes nothing.
    """

    def __init__(self, stop=0.05, swing=1.5, drop=0, end=None, end_detail='',
                 state=SeqState.DRIVE, delay=0.0):
        self.stop, self.swing, self.drop, self.delay = stop, swing, drop, delay
        self.end, self.end_detail = end, end_detail
        self.state, self.detail = state, 'start'
        self.job = None
        self.inbox = []

    def request(self, now, req):
        if self.drop > 0:
            self.drop -= 1
            return
        self.inbox.append((now + self.delay, req))

    def step(self, now):
        for item in [i for i in self.inbox if i[0] <= now + 1e-12]:
            self.inbox.remove(item)
            goal = SeqState.PIVOT if item[1].target == Mode.PIVOT else SeqState.DRIVE
            if self.state != goal:
                self.job = (now, goal)
        if self.job is None:
            return
        t0, goal = self.job
        if now - t0 < self.stop:
            self.state, self.detail = SeqState.STOPPING, 'waiting for the wheels'
        elif now - t0 < self.stop + self.swing:
            self.state = (SeqState.SWITCHING_TO_PIVOT if goal == SeqState.PIVOT
                          else SeqState.SWITCHING_TO_DRIVE)
            self.detail = 'switch motor on'
        else:
            self.state = goal if self.end is None else self.end
            self.detail = f'switched to {goal.name}' if self.end is None else self.end_detail
            self.job = None


def lagging_drive(rig, slip=0.9, tau=0.08, n=6000, dt=1e-3):
    """
    Drive the rig until the first switch request, realising `slip` of the wheel speed.

    A drive that realises only `slip` of the commanded wheel speed, with a first-order lag
    `tau` (a stand-in for the graph's delays); feeds back wheel positions and speeds.
    Return (wheel angle, |wheel speed|) at the first switch request.
    """
    w = angle = 0.0
    for _ in range(n):
        o = rig.tick(1, dt)
        w += dt / tau * (slip * o.wheel_speed - w)
        angle += w * dt
        rig.r.observe_wheel_positions(angle, angle)        # drive mode: both wheels
        rig.r.observe_wheels(rig.now, w * G, w * G)
        if o.switch_request:
            return angle, abs(w)
    return None


def fly_mission(rig, tau=0.08, dt=1e-3, n=40000, speeds_only=False, nudge=None,
                dead_band=0.0, on_switch=ok, stuck=None, slip=1.0, creep=0.0):
    """
    Fly the whole plan through a drive with a first-order lag `tau`.

    Both wheels turn with the reference wheel in drive mode, opposite in pivot mode.
    `nudge(o)` at a switch request may return a pivot-coordinate offset added to the wheels
    then (the wheels creeping after the request). Reference speeds below `dead_band` [rad/s]
    do not move the wheels; `stuck(rig, drive coordinate)` True holds them where they are;
    they make `slip` of the reference; in a switch period the output shafts turn at `creep`
    [rad/s] at least (a variator that does not reach neutral).
    Return the final (drive, pivot) coordinates, the runner's closed_run records and the
    last output.
    """
    st = {'w': 0.0, 'l': 0.0, 'r': 0.0}
    closed = []

    def switched(rig_, o):
        closed.append(rig_.r.closed_run)
        d = nudge(o) if nudge else 0.0
        st['l'] -= d
        st['r'] += d
        if on_switch:
            on_switch(rig_, o)

    o = None
    for _ in range(n):
        o = rig.tick(1, dt, on_switch=switched)
        if o.finished:
            break
        cmd = slip * o.wheel_speed if abs(o.wheel_speed) > dead_band else 0.0
        st['w'] += dt / tau * (cmd - st['w'])
        if stuck is not None and stuck(rig, 0.5 * (st['l'] + st['r'])):
            st['w'] = 0.0
        if creep and o.segment_type.is_switch:
            st['w'] = max(st['w'], creep / G)
        sl = -1.0 if o.mode == Mode.PIVOT else 1.0
        st['l'] += sl * st['w'] * dt
        st['r'] += st['w'] * dt
        if not speeds_only:
            rig.r.observe_wheel_positions(st['l'], st['r'])
        rig.r.observe_wheels(rig.now, sl * st['w'] * G, st['w'] * G)
    return (0.5 * (st['l'] + st['r']), 0.5 * (st['r'] - st['l'])), closed, o


def planned_totals(plan):
    drive = sum(s.wheel_angle for s in plan.segments if s.type == SegmentType.STRAIGHT)
    pivot = sum(s.wheel_angle for s in plan.segments if s.type == SegmentType.PIVOT)
    return drive, pivot

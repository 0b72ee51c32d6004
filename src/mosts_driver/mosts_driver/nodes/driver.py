"""
driver: the MOSTS hardware interface on the robot's microcontroller (managed node).

The same interface as mosts_sim's plant (docs/interfaces.md, the HW rows), published by
the one shared publisher (scvt_ros.hardware.HardwarePublisher); subscribes
scvt/shift_command and pivot_switch/command; /diagnostics at 1 Hz and on every error.

Lifecycle. configure opens the port and returns at once: FAILURE with the reason for a
missing device, a permission problem (with the dialout hint) or a busy port. The link
then waits for the MCU's HELLO (diagnostics "waiting for the MCU hello on <port>";
nothing is published before it); a HELLO of another protocol version closes the port
and takes the node back to unconfigured. activate lets commands through; deactivate
frames the safe command (HOLD, pivot OFF) and writes it without waiting (its ACKs are
logged as they come); cleanup closes the port. ``autostart`` configures and activates at
start and after every failure, from a timer with a backoff (0.5 s doubling to 5 s);
without it a failed node waits in unconfigured. The process ends on a signal only.

One timer at CONTROL_RATE does the port I/O (mosts_driver.pump): every byte there in,
every sample to HardwarePublisher.observe, the tick's newest to publish (and to a shift
step hosted in this process, mosts_bringup's control_host). Nothing waits.
"""
from __future__ import annotations

import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from scvt_core import interfaces as graph
from scvt_msgs.msg import PivotSwitchCommand, ShiftCommand
from scvt_ros.diagnostics import publish_status
from scvt_ros.hardware import HardwarePublisher
from scvt_ros.parameters import declare_and_watch, Param
from scvt_ros.qos import publisher, subscription
from scvt_ros.spin import run_node

from .. import settings
from ..conversion import ClockMapper
from ..engine import link_status, LinkEngine
from ..link import Backoff, LinkState
from ..pump import LinkPump
from ..transport import SerialTransport

SUCCESS, FAILURE = TransitionCallbackReturn.SUCCESS, TransitionCallbackReturn.FAILURE
NODE_PARAMETERS = {k: Param(*spec) for k, spec in settings.NODE_PARAMETERS.items()}
CALIBRATION_PARAMETERS = {k: Param(*v) for k, v in settings.CALIBRATION_PARAMETERS.items()}


class MostsDriver(LifecycleNode):

    def __init__(self, **kwargs):
        super().__init__('driver', **kwargs)
        self._pump: LinkPump | None = None
        self._v: dict = {}
        declare_and_watch(self, {**NODE_PARAMETERS, **CALIBRATION_PARAMETERS}, self._apply)
        # the samples' host monotonic stamps to the node clock: the smallest offset seen,
        # so a descheduled callback does not make the stamps jump back and forth
        self._ros_clock = ClockMapper(drift=1e-3, max_step=0.1)
        self._hw: HardwarePublisher | None = None
        self._subs: list = []
        self._hosted_step: Callable | None = None     # host(): the shift step in-process
        self._active = False
        self._failure = ''                 # why the node is not configured
        self._retry = Backoff(self._v['autostart_retry_min'], self._v['autostart_retry_max'])
        self._retry_at: float | None = None
        self._attempts = 0
        self._finalized = False
        self._diag_pub = publisher(self, DiagnosticArray, graph.DIAGNOSTICS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)     # never sim time
        self._io_timer = self.create_timer(1.0 / graph.CONTROL_RATE, self._on_io,
                                           clock=steady, autostart=False)
        self._retry_timer = self.create_timer(1.0, self._on_retry, clock=steady,
                                              autostart=False)
        self.create_timer(1.0, self._publish_diagnostics, clock=steady)

    # ---- parameters -------------------------------------------------------------------
    def _apply(self, values: dict) -> str | None:
        changed = sorted(k for k, x in values.items() if x != self._v.get(k))
        fixed = [k for k in changed if k not in settings.RUN_TIME]
        if self._pump is not None and fixed:
            return (f'{fixed[0]} takes effect at configure: deactivate and clean up the '
                    'driver first')
        reason = settings.check(values)
        if reason is None:
            self._v = dict(values)
            if {'autostart_retry_min', 'autostart_retry_max'} & set(changed):
                self._retry = Backoff(values['autostart_retry_min'],
                                      values['autostart_retry_max'])
        return reason

    # ---- lifecycle ----------------------------------------------------------------------
    def start(self) -> None:
        """run_node's before_spin: the autostart."""
        if self._v['autostart']:
            self._autostart()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            return self._configure()
        except Exception as exc:  # noqa: BLE001 - rclpy drops it without a word
            self._close()
            return self._configure_failed(f'{type(exc).__name__}: {exc}')

    def _configure_failed(self, reason: str) -> TransitionCallbackReturn:
        self._failure = reason
        self.get_logger().error(f'configure failed: {reason}')
        self._publish_diagnostics()
        return FAILURE

    def _configure(self) -> TransitionCallbackReturn:
        v, now = self._v, time.monotonic()
        conv = settings.build_converter(v)
        engine = LinkEngine(settings.link_config(v, conv.params.scvt.shifting_force_max), conv)
        pump = LinkPump(engine, SerialTransport(v['port'], v['baudrate']))
        err = pump.open(now)
        if err is not None:
            return self._configure_failed(err.reason)
        self._pump, self._failure, self._retry_at = pump, '', None
        self._hw = HardwarePublisher(self, v['base_frame_id'], v['odom_frame_id'],
                                     v['publish_tf'], create=self.create_lifecycle_publisher,
                                     slow_period=1.0 / v['slow_rate'])
        self._subs = [
            subscription(self, PivotSwitchCommand, graph.PIVOT_SWITCH_COMMAND, self._on_pivot)]
        if self._hosted_step is None:
            self._subs.append(subscription(self, ShiftCommand, graph.SHIFT_COMMAND,
                                           lambda m: self.take_shift_command(m.mode,
                                                                             m.shifting_force)))
        self._io_timer.reset()
        self.get_logger().info(f'configured: {v["port"]} open, waiting for the MCU hello')
        return SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        ret = super().on_activate(state)          # enables the lifecycle publishers
        self._active = True
        self._pump.activate(time.monotonic())
        self.get_logger().info('active: commands flow to the MCU')
        return ret

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        self._pump.deactivate(time.monotonic())
        self.get_logger().info('deactivated: safe command (HOLD, pivot OFF) sent')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        self.get_logger().info('cleaned up: port closed')
        return SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._finalized = True
        self._retry_timer.cancel()
        return self.on_error(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._close()
        return SUCCESS

    def _close(self) -> None:
        self._active = False
        self._io_timer.cancel()
        pump, self._pump = self._pump, None
        if pump is not None:
            pump.close()
        for s in self._subs:
            self.destroy_subscription(s)
        self._subs = []
        if self._hw is not None:
            for p in self._hw.publishers:
                self.destroy_lifecycle_publisher(p)
            self._hw = None

    def safe_stop(self) -> None:
        """run_node on a signal: the safe command, then stopped() once acknowledged."""
        self._retry_timer.cancel()
        if self._pump is not None:
            self._active = False
            self._pump.deactivate(time.monotonic())

    def stopped(self) -> bool:
        return self._pump is None or not self._pump.engine.safe_pending

    def destroy_node(self):
        self._close()
        return super().destroy_node()

    def link_snapshot(self) -> dict | None:
        """Return the link's counters and state; None while unconfigured."""
        return self._pump.snapshot(time.monotonic()) if self._pump else None

    # ---- autostart --------------------------------------------------------------------
    def _autostart(self) -> None:
        self._attempts += 1
        if not (self.trigger_configure() == SUCCESS and self.trigger_activate() == SUCCESS):
            self._schedule_retry()

    def _schedule_retry(self) -> None:
        delay = self._retry.next()
        self._retry_at = time.monotonic() + delay
        self._retry_timer.cancel()
        self._retry_timer.timer_period_ns = int(delay * 1e9)
        self._retry_timer.reset()
        self.get_logger().info(f'autostart: next configure attempt in {delay:g} s')

    def _on_retry(self) -> None:
        self._retry_timer.cancel()
        if self._pump is None and not self._finalized:
            self._autostart()

    def _give_up(self, reason: str) -> None:
        """Go back to unconfigured: the link cannot work (protocol version mismatch)."""
        if self._active:
            self.trigger_deactivate()
        self.trigger_cleanup()
        self._failure = reason
        if self._v['autostart']:
            self._schedule_retry()
        self._publish_diagnostics()

    # ---- I/O and commands -------------------------------------------------------------
    def _on_io(self) -> None:
        pump = self._pump
        if pump is None:
            return
        now = time.monotonic()
        step = pump.service(now)
        for ev in step.events:
            self._log(ev.level, ev.text)
        if step.samples and self._active:
            mono = time.monotonic()                 # first: a delay only raises ros - mono
            self._ros_clock.map(mono, self.get_clock().now().nanoseconds * 1e-9)
            offset = self._ros_clock.offset
            hw = self._hw
            for s in step.samples[:-1]:
                hw.observe(s.to_hardware(s.stamp + offset))
            s = step.samples[-1].to_hardware(step.samples[-1].stamp + offset)
            hw.publish(s)
            if self._hosted_step is not None:
                self._hosted_step(s)
        state = pump.engine.state
        if state == LinkState.OK:
            self._retry.reset()
        elif state == LinkState.VERSION_MISMATCH:
            self._give_up(pump.engine.monitor.reason)

    def host(self, step: Callable) -> None:
        """Give each tick's newest sample to ``step``; it commands by take_shift_command."""
        self._hosted_step = step

    def take_shift_command(self, mode: int, force: float) -> None:
        if self._pump is None or not self._active:
            return
        reason = self._pump.shift_command(time.monotonic(), int(mode), float(force))
        if reason:
            self.get_logger().warning(f'shift command refused, HOLD: {reason}',
                                      throttle_duration_sec=1.0)

    def _on_pivot(self, msg: PivotSwitchCommand) -> None:
        if self._pump is None or not self._active:
            return
        reason = self._pump.pivot_command(time.monotonic(), int(msg.direction))
        if reason:
            self.get_logger().warning(f'pivot command refused, OFF: {reason}',
                                      throttle_duration_sec=1.0)

    def _log(self, level: str, text: str) -> None:
        # one call site per severity: rclpy's logger refuses a site that changes it
        log = self.get_logger()
        if level == 'error':
            log.error(text)
            self._publish_diagnostics()
        elif level == 'warn':
            log.warning(text)
        else:
            log.info(text)

    # ---- diagnostics ------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        snap = self.link_snapshot()
        if snap is not None:
            level, message = link_status(snap, self._active)
            kv = snap
        else:
            kv = {'link_state': LinkState.CLOSED.value, 'configure_attempts': self._attempts}
            level, message = ('error', self._failure) if self._failure else \
                ('ok', 'unconfigured (port closed)')
            if self._retry_at is not None:
                kv['retry_in'] = f'{max(0.0, self._retry_at - now):.1f}'
                message += (f'; waiting for {self._v["port"]}: next configure attempt in '
                            f'{kv["retry_in"]} s')
            elif self._failure:
                message += '; waiting for a configure transition'
        publish_status(self, self._diag_pub, 'mosts_driver: link', str(self._v['port']), level,
                       message, kv)


def main(args=None):
    return run_node(MostsDriver, 'driver', args, before_spin=lambda node: node.start())


if __name__ == '__main__':
    main()

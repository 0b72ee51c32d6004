#!/usr/bin/env python3
"""
Benchmark: jitter of a 50 Hz timer in the driver's process while the MCU stalls or is unplugged.

The driver's port I/O, a CONTROL_RATE timer on the same executor, must never hold the
executor.

Runs the real driver node (mosts_driver.nodes.driver.MostsDriver) in this process, on
the executor its main uses (scvt_ros.spin.make_executor), against the MCU emulator
(separate process, 1 kHz telemetry, simulated plant), adds a 50 Hz timer to the node and
measures |period - 20 ms| in three phases: normal, emulator stalled, emulator unplugged
(reconnect with backoff). The fault requests go to the emulator's control socket
without waiting for an answer, so this process only spins.

  source tools/env.sh && python src/mosts_driver/bench/bench_timer_jitter.py \
      [--seconds 4] [--repeat 3] [--json]
Target: p99 jitter < 5 ms in the stall and unplug phases. The 'baseline' phase (driver
unconfigured, port closed) shows what the machine itself gives.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from mosts_driver.nodes.driver import MostsDriver
from mosts_sim.mcu import control_request
from mosts_testing import executable_path, free_domain_id, ros_env
import rclpy
from scvt_ros.spin import make_executor


def control_later(ctl, request):
    """Send a fault request to the emulator, without waiting for its answer."""
    control_request(ctl, request, reply=False)


def pct(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(q * len(v)))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=5.0, help='length of each phase')
    ap.add_argument('--rate', type=float, default=1000.0, help='telemetry rate [Hz]')
    ap.add_argument('--repeat', type=int, default=3, help='repetitions of the phases')
    ap.add_argument('--json', action='store_true', help='print only a JSON summary')
    a = ap.parse_args()
    did = free_domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(did)
    tmp = tempfile.mkdtemp(prefix='mosts-bench-')
    port, ctl = os.path.join(tmp, 'mcu'), os.path.join(tmp, 'mcu.ctl')
    emu = subprocess.Popen([executable_path('mosts_sim', 'mcu_emulator'), '--port', port,
                            '--control', ctl, '--telemetry-rate', str(a.rate)],
                           env=ros_env(did), stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    try:
        while not os.path.exists(ctl):
            time.sleep(0.05)
        rclpy.init(args=['--ros-args', '-p', f'port:={port}'])
        node = MostsDriver()
        ex = make_executor()
        ex.add_node(node)
        stamps = []
        node.create_timer(0.02, lambda: stamps.append(time.monotonic()))

        say = (lambda *x, **k: None) if a.json else print
        results = {}

        def phase(name, action):
            stamps.clear()
            if action:
                action()
            end = time.monotonic() + a.seconds
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.05)
            periods = [b - x for x, b in zip(stamps, stamps[1:])]
            jit = [abs(p - 0.02) * 1e3 for p in periods]
            snap = node.link_snapshot() or {
                'link_state': 'closed', 'frames_ok': 0, 'reconnects': 0}
            results.setdefault(name, []).append(pct(jit, 0.99))
            say(f'{name:10s} ticks {len(stamps):4d}  jitter p50 {statistics.median(jit):6.3f} '
                f'ms  p99 {pct(jit, 0.99):6.3f} ms  max {max(jit):6.3f} ms   '
                f'link {snap["link_state"]:12s} frames_ok {snap["frames_ok"]} '
                f'reconnects {snap["reconnects"]}', flush=True)
            return pct(jit, 0.99)

        say(f'telemetry {a.rate:g} Hz, phases of {a.seconds:g} s, 50 Hz timer in the '
            'driver process')
        for _ in range(a.repeat):
            phase('baseline', None)     # driver unconfigured: what this machine gives
            assert node.trigger_configure().name == 'SUCCESS'
            node.trigger_activate()
            phase('normal', None)
            phase('stall', lambda: control_later(ctl, {'cmd': 'stall',
                                                       'seconds': a.seconds - 1.0}))
            phase('unplug', lambda: control_later(ctl, {'cmd': 'unplug',
                                                        'seconds': a.seconds - 1.0}))
            node.trigger_deactivate()
            node.trigger_cleanup()
        summary = {f'{k}_p99_jitter_ms_median': round(statistics.median(v), 3)
                   for k, v in results.items()}
        summary['target_p99_ms'] = 5.0
        summary['stall_pass'] = summary['stall_p99_jitter_ms_median'] < 5.0
        summary['unplug_pass'] = summary['unplug_p99_jitter_ms_median'] < 5.0
        summary['telemetry_rate_hz'] = a.rate
        if a.json:
            print(json.dumps(summary))
        else:
            for k, v in summary.items():
                print(f'{k}: {v}')
        node.destroy_node()
        rclpy.try_shutdown()
    finally:
        emu.terminate()
        emu.wait(5)
    return 0


if __name__ == '__main__':
    sys.exit(main())

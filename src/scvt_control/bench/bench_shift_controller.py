#!/usr/bin/env python3
"""
Benchmark of the shift controller (not a test: prints figures, asserts nothing).

1. Per-step compute time of the control core (ShiftSupervisor.decide +
   ShiftControlLaw.compute, and the ForceEstimator update), median and p99.
2. The shift_controller node's achieved loop rate and period jitter (median, p99 of
   |period - 1/rate|) with scvt/state and motor/state arriving at 1 kHz from another
   process (src/scvt_control/test/shift_test_plant.py), read from the loop_period field
   of shift_controller/status; plus how many status messages arrived per second.

    python src/scvt_control/bench/bench_shift_controller.py [--seconds 5] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, '..', '..', '..'))


def bench_core(n: int = 20000) -> dict:
    from scvt_core.control import ShiftControlLaw, ShiftSupervisor
    from scvt_core.estimator import ForceEstimator
    from scvt_core.params import load_parameters
    p = load_parameters()
    law = ShiftControlLaw(p.scvt, lookahead=5e-4)
    sup = ShiftSupervisor(p.scvt)
    est = ForceEstimator(p)
    law_ns, est_ns = np.empty(n), np.empty(n)
    pc = time.perf_counter_ns
    for k in range(n):
        t = k * 1e-3
        th = 0.5 + 0.1 * math.sin(t)
        t0 = pc()
        est.update_motor(t, 20.0, 700.0 + t)
        est.update_outputs(t, 30.0, 30.0)
        e = est.estimate()
        t1 = pc()
        sup.update_state(t, th, 0.1)
        sup.update_reference(t, True, 0.5, 0.0, 0.0)
        sup.update_forces(t, e.input_force, e.output_force)
        d = sup.decide(t)
        if not d.hold:
            law.compute(th, 0.1, e.input_force, e.output_force, 0.5, 0.0, 0.0)
        t2 = pc()
        est_ns[k], law_ns[k] = t1 - t0, t2 - t1
    us = 1e-3
    return {'law_step_median_us': float(np.median(law_ns) * us),
            'law_step_p99_us': float(np.percentile(law_ns, 99) * us),
            'estimator_step_median_us': float(np.median(est_ns) * us),
            'estimator_step_p99_us': float(np.percentile(est_ns, 99) * us)}


def bench_node(seconds: float) -> dict:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    import mosts_testing as testing
    from scvt_msgs.msg import ShiftControllerStatus, ShiftReference

    did = testing.free_domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(did)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env = testing.ros_env(did)
    plant = subprocess.Popen(
        [sys.executable, os.path.join(ROOT, 'src', 'scvt_control', 'test', 'shift_test_plant.py'),
         '--theta0', '0.5'], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True)
    ctrl = testing.NodeProcess('scvt_control', 'shift_controller', [
        '--ros-args', '--params-file', os.path.join(ROOT, 'config', 'mosts.yaml'),
        '-p', 'force_source:=state'], domain_id=did, name='bench_shift_controller')
    rclpy.init()
    node = rclpy.create_node('bench_shift_probe')
    periods, arrivals, states = [], [], []
    recording = [False]

    def on_status(msg):
        if recording[0]:
            periods.append(msg.loop_period)
            arrivals.append(time.monotonic())
            states.append(msg.state)

    node.create_subscription(ShiftControllerStatus, 'shift_controller/status', on_status,
                             qos_profile_sensor_data)
    pub = node.create_publisher(ShiftReference, 'scvt/shift_reference',
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        ctrl.wait_for_output('shift_controller running', 20)
        t_end = time.monotonic() + 3.0
        while time.monotonic() < t_end:            # discovery, settle
            ref = ShiftReference(mode=ShiftReference.MODE_REGULATE, variator_angle=0.5)
            pub.publish(ref)
            ex.spin_once(timeout_sec=0.05)
        recording[0] = True
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            ex.spin_once(timeout_sec=0.05)
        recording[0] = False
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        ctrl.stop()
        plant.send_signal(2)
        try:
            plant.wait(10)
        except subprocess.TimeoutExpired:
            plant.kill()
    per = np.array([p for p in periods if math.isfinite(p) and p > 0])
    if per.size == 0:
        return {'node_error': 'no status received'}
    jitter = np.abs(per - 1e-3)
    running = float(np.mean(np.array(states) == ShiftControllerStatus.STATE_RUNNING))
    return {'node_rate_hz_from_median_period': float(1.0 / np.median(per)),
            'node_rate_hz_from_mean_period': float(1.0 / np.mean(per)),
            'node_period_median_ms': float(np.median(per) * 1e3),
            'node_period_p99_ms': float(np.percentile(per, 99) * 1e3),
            'node_period_max_ms': float(per.max() * 1e3),
            'node_jitter_median_ms': float(np.median(jitter) * 1e3),
            'node_jitter_p99_ms': float(np.percentile(jitter, 99) * 1e3),
            'status_received_per_s': float(len(periods) / seconds),
            'fraction_running': running,
            'states_seen': sorted({int(s) for s in states}), 'seconds': seconds}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    ap.add_argument('--seconds', type=float, default=5.0)
    ap.add_argument('--steps', type=int, default=20000)
    ap.add_argument('--no-node', action='store_true', help='only the core benchmark')
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)
    res = {'cpu_count': os.cpu_count(), **bench_core(a.steps)}
    if not a.no_node:
        res.update(bench_node(a.seconds))
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        for k, v in res.items():
            print(f'{k:36s} {v:.4g}' if isinstance(v, float) else f'{k:36s} {v}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

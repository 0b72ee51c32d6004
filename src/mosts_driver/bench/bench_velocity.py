#!/usr/bin/env python3
"""
Benchmark: noise and lag of the driver's speed estimate, old against new.

old: the count difference over a 5 ms window of MCU time (what the driver used before).
new: mosts_driver.conversion.VelocityFilter, the alpha-beta filter of config/driver.yaml
     (velocity_bandwidth, velocity_damping), run on every 1 kHz telemetry frame.

Both see the same quantised positions at 1 kHz: the 14-bit variator sensor
(0.38 mrad per count, rounded) and the 4000-count encoders (1.57 mrad, floored), as the
MCU emulator makes them. Figures:

  noise_rms / noise_max  error of the rate at a constant speed (quantised ramp) [rad/s]
  toggle_rms / toggle_max  the rate of a position at rest on a count boundary, toggling
                         by one count (seeded noise of 0.2 counts) [rad/s]: the limit
                         cycle a count difference turns into velocity steps
  accel_lag              lag under a constant acceleration [ms]
  sine_lag / sine_gain   delay [ms] and gain of the rate of a 2 Hz sine, 0.3 rad
  cost_us                time of one update [us] (this machine, for scale)

  source tools/env.sh && python src/mosts_driver/bench/bench_velocity.py [--json]
      [--bandwidth 30] [--damping 0.707]
"""
import argparse
import json
import math
import random
import sys
import time

from mosts_driver.conversion import VelocityFilter
from mosts_driver.settings import NODE_PARAMETERS
import yaml

T = 0.001
SENSORS = {'variator': (2 * math.pi / 16384, round, (0.02, 0.3, 2.0)),
           'encoder': (2 * math.pi / 4000, math.floor, (5.0, 50.0, 400.0))}


class CountDifference:
    """The old estimate: position difference over the last ``window`` s of MCU time."""

    def __init__(self, window=0.005):
        self.window = window
        self.buf = []

    def update(self, t, z):
        self.buf.append((t, z))
        while len(self.buf) > 2 and t - self.buf[1][0] >= self.window:
            self.buf.pop(0)
        t0, z0 = self.buf[0]
        return (z - z0) / (t - t0) if t > t0 else 0.0


def quantiser(q, rounding):
    return lambda x: rounding(x / q) * q


def rates(make, positions):
    f = make()
    return [f.update(k * T, z) for k, z in enumerate(positions)]


def rms(xs):
    return math.sqrt(sum(x * x for x in xs) / len(xs))


def figures(make, q, rounding, speeds):
    quant = quantiser(q, rounding)
    out = {}
    errs = []
    for v in speeds:
        est = rates(make, [quant(v * k * T + 0.37 * q) for k in range(3000)])[300:]
        errs += [e - v for e in est]
    out['noise_rms'], out['noise_max'] = rms(errs), max(abs(e) for e in errs)
    rng = random.Random(3)
    edge = 0.5 * q if rounding is round else q          # where the code changes
    est = rates(make, [quant(edge + rng.gauss(0.0, 0.2 * q)) for _ in range(5000)])[300:]
    out['toggle_rms'], out['toggle_max'] = rms(est), max(abs(e) for e in est)
    a = 5.0 if q < 1e-3 else 200.0
    est = rates(make, [quant(0.5 * a * (k * T) ** 2) for k in range(3000)])
    out['accel_lag_ms'] = 1e3 * sum((a * k * T - est[k]) / a for k in range(1500, 3000)) / 1500
    amp, freq = (0.3, 2.0) if q < 1e-3 else (20.0, 2.0)
    est = rates(make, [quant(amp * math.sin(2 * math.pi * freq * k * T)) for k in range(4000)])
    w = 2 * math.pi * freq
    cc = cs = ss = yc = ys = 0.0
    for k in range(500, 4000):
        c, s = math.cos(w * k * T), math.sin(w * k * T)
        cc, cs, ss = cc + c * c, cs + c * s, ss + s * s
        yc, ys = yc + est[k] * c, ys + est[k] * s
    det = cc * ss - cs * cs
    ca, sb = (yc * ss - ys * cs) / det, (ys * cc - yc * cs) / det
    out['sine_lag_ms'] = 1e3 * math.atan2(sb, ca) / w
    out['sine_gain'] = math.hypot(ca, sb) / (amp * w)
    f = make()
    n = 20000
    t0 = time.perf_counter()
    for k in range(n):
        f.update(k * T, k * 1e-4)
    out['cost_us'] = (time.perf_counter() - t0) / n * 1e6
    return out


def main():
    defaults = {k: NODE_PARAMETERS[k][0] for k in ('velocity_bandwidth', 'velocity_damping')}
    ap = argparse.ArgumentParser(description=__doc__.strip().split('\n')[0])
    ap.add_argument('--bandwidth', type=float, default=defaults['velocity_bandwidth'],
                    help="natural frequency [Hz] (default: the driver's)")
    ap.add_argument('--damping', type=float, default=defaults['velocity_damping'])
    ap.add_argument('--json', action='store_true', help='print only a JSON summary')
    a = ap.parse_args()
    estimators = {'old': CountDifference,
                  'new': lambda: VelocityFilter(a.bandwidth, a.damping)}
    result = {'new_filter': {'bandwidth_hz': a.bandwidth, 'damping': a.damping},
              'old_window_s': 0.005, 'telemetry_rate_hz': 1.0 / T}
    for sensor, (q, rounding, speeds) in SENSORS.items():
        result[sensor] = {'count_rad': q, 'one_count_per_window_rad_s': q / 0.005,
                          **{name: {k: round(v, 5) for k, v in
                                    figures(make, q, rounding, speeds).items()}
                             for name, make in estimators.items()}}
    if a.json:
        print(json.dumps(result))
        return 0
    print(f'speed estimate at {1.0 / T:g} Hz: old = 5 ms count difference, new = '
          f'alpha-beta {a.bandwidth:g} Hz, damping {a.damping:g}')
    for sensor in SENSORS:
        r = result[sensor]
        print(f'\n{sensor}: one count = {r["count_rad"] * 1e3:.3f} mrad '
              f'({r["one_count_per_window_rad_s"]:.3f} rad/s over 5 ms)')
        print(yaml.safe_dump({'old': r['old'], 'new': r['new']}, sort_keys=False).rstrip())
    return 0


if __name__ == '__main__':
    sys.exit(main())

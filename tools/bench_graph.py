#!/usr/bin/env python3
"""The paper mission through the whole graph, N times per profile: outcomes and cost.

Each run is `python -m mosts_bringup.demo --out DIR` (the production launch path) with
``--hardware sim`` (the plant on its simulated clock) or ``--hardware hil`` (the driver
against the MCU emulator on a pseudo-terminal, wall time), optionally beside a busy
loop (one Python process spinning on a core). Per profile it reports:

- missions completed of N;
- final pose error against the plan (last /odom of the bag) [% of the path length];
- energy counted back to the starting motor speed against the batch model [%];
- the shift loop's period (ShiftControllerStatus.loop_period in the bag): p50, p99, max;
- HOLD-on-stale events (the controller going from RUNNING to STALE) per run;
- state-to-command latency (the recorder's receipt of a command less its state's stamp);
- the tracking error's peak while tracking [deg] (the batch: about 0.21 deg);
- CPU of each process over the mission (utime + stime from /proc) [cores].

    python tools/bench_graph.py --runs 5 --profiles sim,hil,hil+busy --json
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))
TICK = os.sysconf('SC_CLK_TCK')


def _descendants(root: int) -> dict[int, str]:
    """pid -> executable name of every process below ``root``."""
    parent, name = {}, {}
    for d in os.listdir('/proc'):
        if not d.isdigit():
            continue
        try:
            with open(f'/proc/{d}/stat') as fh:
                stat = fh.read()
            with open(f'/proc/{d}/cmdline', 'rb') as fh:
                argv = [a.decode(errors='replace') for a in fh.read().split(b'\0') if a]
        except OSError:
            continue
        parent[int(d)] = int(stat[stat.rindex(')') + 2:].split()[1])
        exe = next((os.path.basename(a) for a in argv[1:2] if not a.startswith('-')),
                   os.path.basename(argv[0]) if argv else '?')
        if len(argv) > 2 and argv[1] == '-m':
            exe = argv[2]
        name[int(d)] = exe
    out, todo = {}, [root]
    while todo:
        p = todo.pop()
        for c, pp in parent.items():
            if pp == p and c not in out:
                out[c] = name[c]
                todo.append(c)
    return out


def _cpu(pid: int) -> float | None:
    try:
        with open(f'/proc/{pid}/stat') as fh:
            f = fh.read()
    except OSError:
        return None
    fields = f[f.rindex(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / TICK


class CpuSampler(threading.Thread):
    """Samples the CPU time of every descendant of ``root`` once a second; the mission
    window is marked from the demo's own output lines."""

    def __init__(self, root: int):
        super().__init__(daemon=True)
        self.root, self.stop = root, threading.Event()
        self.samples: dict[int, list] = {}      # pid -> [(t, cpu)]
        self.names: dict[int, str] = {}

    def run(self):
        while not self.stop.is_set():
            now = time.monotonic()
            for pid, exe in _descendants(self.root).items():
                c = _cpu(pid)
                if c is not None:
                    # an ended process (a zombie) has no cmdline: keep the name it had
                    if exe != '?' or pid not in self.names:
                        self.names[pid] = exe
                    self.samples.setdefault(pid, []).append((now, c))
            self.stop.wait(1.0)

    def cores(self, t0: float, t1: float) -> dict[str, float]:
        out: dict[str, float] = {}
        for pid, s in self.samples.items():
            inside = [x for x in s if t0 <= x[0] <= t1]
            if len(inside) >= 2:
                name = self.names[pid]
                out[name] = out.get(name, 0.0) + (inside[-1][1] - inside[0][1]) / (t1 - t0)
        return out


def _bag_figures(bag: str) -> dict:
    """Final pose, the loop's periods, HOLD-on-stale events, the tracking error peak and
    state-to-command latency (the recorder's receipt of a command less the stamp of the
    state it answers, an upper bound of the controller's share) from a bag."""
    from pathlib import Path

    from rosbags.highlevel import AnyReader
    pose, periods, latency, stale, peak, last = None, [], [], 0, 0.0, None
    topics = ('/odom', '/shift_controller/status', '/scvt/shift_command')
    with AnyReader([Path(bag)]) as r:
        cons = [c for c in r.connections if c.topic in topics]
        for c, t, raw in r.messages(connections=cons):
            m = r.deserialize(raw, c.msgtype)
            if c.topic == '/odom':
                q = m.pose.pose.orientation
                pose = (m.pose.pose.position.x, m.pose.pose.position.y,
                        math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y ** 2 + q.z ** 2)))
            elif c.topic == '/scvt/shift_command':
                stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
                if stamp > 0:
                    latency.append(t * 1e-9 - stamp)
            else:
                if m.state == m.STATE_STALE and last == m.STATE_RUNNING:
                    stale += 1
                last = m.state
                if m.state == m.STATE_RUNNING:
                    if math.isfinite(m.loop_period) and m.loop_period > 0:
                        periods.append(m.loop_period)
                    if m.reference_mode == 1:               # TRACK
                        peak = max(peak, abs(m.tracking_error))
    return {'pose': pose, 'periods': periods, 'latency': latency, 'stale_events': stale,
            'tracking_peak': peak}


def one_run(hardware: str, folder: str, timeout: float) -> dict:
    cmd = [sys.executable, '-m', 'mosts_bringup.demo', '--hardware', hardware, '--out', folder,
           '--timeout', str(timeout)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=ROOT)
    sampler = CpuSampler(proc.pid)
    sampler.start()
    t_start = t_end = None
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if 'accepted' in line and t_start is None:
            t_start = time.monotonic()
        if ('mission completed' in line or 'mission ended' in line) and t_end is None:
            t_end = time.monotonic()
    rc = proc.wait()
    sampler.stop.set()
    sampler.join()
    out = {'rc': rc, 'completed': any('mission completed' in x for x in lines),
           'message': next((x.strip() for x in lines if 'mission c' in x or 'mission e' in x),
                           lines[-1].strip() if lines else '')}
    if t_start and t_end and t_end > t_start + 2:
        out['mission_wall'] = t_end - t_start
        out['cpu'] = sampler.cores(t_start, t_end)
    report = os.path.join(folder, 'report.json')
    if os.path.isfile(report):
        with open(report) as fh:
            rep = json.load(fh)
        out['energy_counted_back'] = rep.get('mission_energy_at_start_speed')
    bag = os.path.join(folder, 'bag')
    if os.path.isdir(bag):
        out.update(_bag_figures(bag))
    return out


def _pct(values, q):
    if not values:
        return math.nan
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q / 100.0 * (len(v) - 1))))]


def profile(name: str, runs: int, timeout: float, plan, batch_energy: float) -> dict:
    hardware, busy = name.split('+')[0], name.endswith('+busy')
    spinner = subprocess.Popen([sys.executable, '-c', 'while True: pass']) if busy else None
    results = []
    try:
        for i in range(runs):
            with tempfile.TemporaryDirectory(prefix=f'bench-{hardware}-') as folder:
                r = one_run(hardware, folder, timeout)
            results.append(r)
            print(f'  {name} run {i + 1}/{runs}: {r["message"]}', file=sys.stderr, flush=True)
    finally:
        if spinner is not None:
            spinner.kill()
            spinner.wait()
    px, py, _ = plan.pose
    pose_err = [100 * math.hypot(r['pose'][0] - px, r['pose'][1] - py) / plan.length
                for r in results if r.get('pose')]
    energy = [100 * (r['energy_counted_back'] / batch_energy - 1) for r in results
              if r.get('energy_counted_back')]
    periods = [p for r in results for p in r.get('periods', [])]
    latency = [x for r in results for x in r.get('latency', [])]
    peaks = [math.degrees(r['tracking_peak']) for r in results if 'tracking_peak' in r]
    cpu: dict[str, list] = {}
    for r in results:
        for k, v in r.get('cpu', {}).items():
            cpu.setdefault(k, []).append(v)
    return {
        'runs': runs, 'completed': sum(r['completed'] for r in results),
        'messages': [r['message'] for r in results if not r['completed']],
        'pose_error_pct': {'median': statistics.median(pose_err) if pose_err else math.nan,
                           'max': max(pose_err, default=math.nan)},
        'energy_vs_batch_pct': {'median': statistics.median(energy) if energy else math.nan,
                                'min': min(energy, default=math.nan),
                                'max': max(energy, default=math.nan)},
        'loop_period_ms': {'p50': 1e3 * _pct(periods, 50), 'p99': 1e3 * _pct(periods, 99),
                           'max': 1e3 * max(periods, default=math.nan), 'samples': len(periods)},
        'hold_on_stale_events': [r.get('stale_events') for r in results],
        'state_to_command_ms': {'p50': 1e3 * _pct(latency, 50), 'p99': 1e3 * _pct(latency, 99),
                                'samples': len(latency)},
        'tracking_peak_deg': {'median': statistics.median(peaks) if peaks else math.nan,
                              'max': max(peaks, default=math.nan)},
        'mission_wall_s_median': statistics.median(
            [r['mission_wall'] for r in results if 'mission_wall' in r] or [math.nan]),
        'cpu_cores_median': {k: round(statistics.median(v), 3) for k, v in sorted(cpu.items())},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=20)
    ap.add_argument('--profiles', default='sim,hil,hil+busy')
    ap.add_argument('--timeout', type=float, default=240.0, help='per mission [s]')
    ap.add_argument('--json', action='store_true')
    a = ap.parse_args(argv)
    from mosts_sim import batch
    from scvt_core.params import load_parameters
    from scvt_core.planning import plan_mission

    class Plan:
        p = plan_mission(os.path.join(ROOT, 'config', 'missions', 'paper.yaml'),
                         load_parameters(), predict=False)
        end = p.sample(p.duration, prediction=False)
        pose, length = (end.x, end.y, end.yaw), p.total_distance
    ref = batch.run_mission(None, load_parameters()).energy_counted_back
    out = {'batch_energy_counted_back': ref, 'date': time.strftime('%Y-%m-%d'),
           'cpus': os.cpu_count(), 'profiles': {}}
    for name in [x for x in a.profiles.split(',') if x]:
        out['profiles'][name] = profile(name, a.runs, a.timeout, Plan, ref)
        print(f'{name}: {json.dumps(out["profiles"][name])}', file=sys.stderr, flush=True)
    print(json.dumps(out, indent=1) if a.json else json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(main())

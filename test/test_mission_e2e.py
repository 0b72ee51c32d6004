"""The paper's mission end to end through the simulated graph, as ``make demo`` runs it.

One run for the whole module: recorder, plant, shift controller, pivot sequencer and
variator planner as separate processes over DDS (mosts_bringup.launcher: the launch
file's graph), every node on the plant's /clock (use_sim_time), the mission sent to
follow_mission once the recorder records, the processes ended with SIGINT, then the
bag read (rosbags) and accounted by ``energy_report``. The energy is compared with the
batch reference (mosts_sim.batch, the same cores in one process).

The simulation runs at real time (real_time_factor 1): the plant's integration tick is
a fixed wall period, so at a factor of 2 the shift controller gets half its states per
simulated second, below the rate its loop is designed for.
"""
import math
import os
import re

from e2e_support import mission_fixture, uncovered_segments, wrap
from scvt_core import interfaces


sim_run = mission_fixture('sim', use_sim_time=True, name='sim_run')
# the bound of the differential drive's draw per second the graph's mission is longer than
# its plan [W]: measured 35-40 J/s (missions of 23.0-27.0 s against the plan's 22 s)
DIFFDRIVE_WAIT_POWER = 60.0


def _mission(run):
    rows = run.mission_rows()
    assert len(rows) == 1, [(r['number'], r['end']) for r in rows]
    return rows[0]


def test_mission_succeeds(sim_run):
    o = sim_run.outcome
    assert o is not None and o.finished, 'no result from follow_mission\n' + sim_run.logs
    assert o.success, f'{o.message}\n{sim_run.logs}'


def test_final_pose_in_the_bag_is_the_plans_end(sim_run, paper_plan):
    x, y, yaw = sim_run.final_pose()
    px, py, pyaw = paper_plan.pose
    err = math.hypot(x - px, y - py)
    dyaw = math.degrees(abs(wrap(yaw - pyaw)))
    print(f'final pose ({x:.3f}, {y:.3f}, {math.degrees(yaw):.2f} deg), plan ({px:.3f}, '
          f'{py:.3f}, {math.degrees(pyaw):.2f} deg): {err:.3f} m = '
          f'{100 * err / paper_plan.length:.2f} % of {paper_plan.length:.1f} m, heading '
          f'{dyaw:.2f} deg')
    assert err <= 0.01 * paper_plan.length
    assert dyaw <= 1.0


def test_energy_counted_back_matches_the_batch(sim_run, batch_reference):
    m = _mission(sim_run)
    assert not uncovered_segments(sim_run.report), \
        ('the bag misses part of the mission', uncovered_segments(sim_run.report))
    e, ref = m['energy_at_start_speed'], batch_reference.energy_counted_back
    print(f"MOSTS energy counted back {e:.1f} J (raw {m['energy']:.1f} J), batch {ref:.1f} J "
          f'({100 * (e - ref) / ref:+.2f} %)')
    assert abs(e - ref) <= 0.05 * ref


def test_differential_drive_of_the_bag_is_the_batchs_over_a_longer_window(
        sim_run, batch_reference, paper_plan):
    """
    The bag's differential drive runs on the graph's wheel speeds, the batch's on the plan's.

    The graph's mission is longer than its plan (its plan clock waits at each switch), and
    the paper's differential drive draws power while the robot waits: the bag's energy is
    the batch's, within 5 %, plus at most DIFFDRIVE_WAIT_POWER for each second more.
    """
    m = _mission(sim_run)
    base = m['baseline']
    assert base.get('available'), base
    dd, ref = base['energy'], batch_reference.diffdrive_energy
    extra = max(0.0, m['duration'] - paper_plan.duration)
    print(f'differential drive: bag {dd:.1f} J over {m["duration"]:.2f} s, batch {ref:.1f} J '
          f'over the plan\'s {paper_plan.duration:.2f} s ({100 * (dd - ref) / ref:+.2f} %, '
          f'{(dd - ref) / extra if extra > 0 else 0.0:.1f} J per second more)')
    assert 0.95 * ref <= dd <= 1.05 * ref + DIFFDRIVE_WAIT_POWER * extra


def test_motor_speed_stays_in_the_papers_band(sim_run):
    band = _mission(sim_run)['motor_speed_rpm_after_startup']
    assert band, 'no motor speed in the mission window'
    print(f"motor speed after start-up {band['min']:.0f}..{band['max']:.0f} rpm")
    assert 6500.0 <= band['min'] and band['max'] <= 7000.0


def test_every_node_exits_cleanly_on_sigint(sim_run):
    print('exit codes', sim_run.codes)
    assert sim_run.codes and all(c == 0 for c in sim_run.codes.values()), \
        (sim_run.codes, sim_run.logs)
    assert not sim_run.tracebacks, (sim_run.tracebacks, sim_run.logs)


def _rate(topic):
    """(rate [Hz] or None, what it holds while) of a contract topic."""
    m = re.match(r'\s*([0-9.]+)\s*Hz(.*)', topic.rate)
    if not m:
        return None, ''
    return float(m.group(1)), m.group(2)


def test_bag_holds_every_recorded_topic_at_a_plausible_count(sim_run):
    m = _mission(sim_run)
    window = m['t_end'] - m['t_start']
    switching = sum(s['t_end'] - s['t_start'] for s in sim_run.report['segments']
                    if s['type'] in ('switch_to_pivot', 'switch_to_drive'))
    counts = sim_run.view.counts
    short = {}
    for name in interfaces.recorded_topics():
        topic = interfaces.topic(name)
        recorded = '/' + name.lstrip('/')
        assert recorded in counts, f'{recorded} is not in the bag ({sorted(counts)})'
        rate, qualifier = _rate(topic)
        if rate is None:
            continue                                # on demand (cmd_vel): any count
        span = switching if 'swinging' in qualifier else window
        # loose: the 2-core machine is shared; a stream that stopped or never started
        # falls far below this
        if counts[recorded] < 0.3 * rate * span:
            short[recorded] = (counts[recorded], f'{rate:g} Hz x {span:.1f} s')
    print(f'bag over a {window:.1f} s mission: ' + ', '.join(
        f'{t} {n}' for t, n in sorted(counts.items())))
    assert not short, short


def test_report_has_one_mission_that_ended_done(sim_run, paper_plan):
    m = _mission(sim_run)
    assert m['end'] == 'done', m['end']
    assert m['name'] == 'paper'
    labels = {s['label'] for s in sim_run.report['segments'] if s['mission'] == m['number']}
    assert set(paper_plan.labels) <= labels, labels
    states = sim_run.view.messages['/mission/state']
    assert states and states[-1][1].segment_type == states[-1][1].SEGMENT_DONE


def test_figures_are_written(sim_run):
    figures = sim_run.report.get('figures') or []
    assert len(figures) >= 5, figures
    for f in figures:
        assert os.path.dirname(f) == sim_run.figures, f
        with open(f, 'rb') as fh:
            head = fh.read(8)
        assert head == b'\x89PNG\r\n\x1a\n', f
        assert os.path.getsize(f) > 5000, f

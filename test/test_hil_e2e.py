"""Hardware-in-the-loop: the same mission through mosts_driver + the MCU emulator (driven
by the plant model) over a pseudo-terminal, compared with the pure-sim run: same final
pose within 2 % of the path length, same energy within 5 % (issue 8).

Opt-in (MOSTS_HIL_TEST=1): the targets are met on a quiet 2-core machine (fifth
session, after the planner's closing rule: 10 of 10 missions complete, pose 0.28-1.06 %
of the path from the sim run's, energy +0.45 to +4.15 %), but a loaded or slowed machine
breaks the loop (0 of 4 while the shared machine ran ~60 % slower: telemetry gaps, the
variator running away), so it cannot gate CI. See the README ("Known limits") and issue
8's note. The assertions are the issue's targets.
"""
import math
import os
import tempfile

import pytest

from e2e_support import PAPER_MISSION, expected_pose, run_mission, uncovered_segments
from test_mission_e2e import _bag_summary

pytestmark = pytest.mark.skipif(os.environ.get('MOSTS_HIL_TEST') != '1',
                                reason='opt-in: a loaded or slowed 2-core machine breaks the HIL '
                                       'loop; run with MOSTS_HIL_TEST=1')


def _pose(bag):
    _, odom, _ = _bag_summary(bag)
    p, q = odom.pose.pose.position, odom.pose.pose.orientation
    return p.x, p.y, 2.0 * math.atan2(q.z, q.w)


def test_hil_matches_sim():
    sim = run_mission(tempfile.mkdtemp(prefix='mosts-hil-ref-'), hardware='sim')
    hil = run_mission(tempfile.mkdtemp(prefix='mosts-hil-'), hardware='hil', timeout=150.0)
    assert sim.outcome.success, sim.outcome.message
    assert hil.outcome.success, f'{hil.outcome.message}\n{hil.logs[-6000:]}'
    for run in (sim, hil):        # both bags hold the whole mission (energy from the start)
        assert not uncovered_segments(run.report), uncovered_segments(run.report)
    length = expected_pose(PAPER_MISSION)[3]
    (xs, ys, _), (xh, yh, _) = _pose(sim.bag), _pose(hil.bag)
    es, eh = sim.report['mission_energy'], hil.report['mission_energy']
    print(f'HIL vs sim: final pose {math.hypot(xs - xh, ys - yh):.3f} m apart '
          f'({100 * math.hypot(xs - xh, ys - yh) / length:.2f} % of {length:.1f} m), energy '
          f'{eh:.1f} J vs {es:.1f} J ({100 * (eh - es) / es:+.2f} %)')
    assert math.hypot(xs - xh, ys - yh) <= 0.02 * length
    assert abs(eh - es) <= 0.05 * es

"""Hardware-in-the-loop: the same mission through mosts_driver + the MCU emulator (driven
by the plant model) over a pseudo-terminal, compared with the pure-sim run: same final
pose within 2 % of the path length, same energy within 5 % (issue 8).

Part of `make test` since the seventh session (``MOSTS_HIL_TEST=0`` leaves it out, e.g.
on a machine known to be too slow to emulate an MCU in real time). Before, it was
opt-in: a loaded or slowed machine broke the loop (the README's "Known limits" has the
history). After the fixes since (staleness by sample age, the emulator's clock, the
planner's and sequencer's executor), on this 2-core machine: before the executor mend
12 of 12 within the targets beside two to four busy loops at normal priority; after it
2 of 2 alone, 2 of 2 beside one and 2 of 2 beside two busy loops at the graph's own
priority (nice -10: about one core left), pose 0.28-0.68 % of 20 m from the sim run's,
energy +1.1 to +2.0 %. The assertions are the issue's targets.
"""
import math
import os
import tempfile

import pytest

from e2e_support import PAPER_MISSION, expected_pose, run_mission, uncovered_segments
from test_mission_e2e import _bag_summary

pytestmark = pytest.mark.skipif(os.environ.get('MOSTS_HIL_TEST') == '0',
                                reason='left out with MOSTS_HIL_TEST=0')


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

"""scvt_control.testing: the scheduling a NodeProcess asks for in its child (nice value,
SCHED_FIFO), or the note it leaves in the log when the machine refuses it."""
import os
import subprocess
import sys

from scvt_control.testing import _set_priority

PROBE = 'import os; print(os.sched_getscheduler(0), os.sched_getparam(0).sched_priority, os.nice(0))'


def _child(nice, rt):
    return subprocess.run([sys.executable, '-c', PROBE], capture_output=True, text=True,
                          preexec_fn=lambda: _set_priority(nice, rt), timeout=30)


def test_fifo_priority_is_set_or_refused_with_a_note():
    p = _child(0, 10)
    assert p.returncode == 0, p.stderr
    policy, prio, _ = (int(x) for x in p.stdout.split())
    if 'SCHED_FIFO 10 refused' in p.stderr:
        assert policy == os.SCHED_OTHER and prio == 0
    else:
        assert (policy, prio) == (os.SCHED_FIFO, 10), p.stderr


def test_nice_only_keeps_normal_scheduling():
    base = os.nice(0)
    p = _child(5, 0)
    assert p.returncode == 0, p.stderr
    policy, prio, nice = (int(x) for x in p.stdout.split())
    assert (policy, prio) == (os.SCHED_OTHER, 0)
    assert nice == min(19, base + 5)

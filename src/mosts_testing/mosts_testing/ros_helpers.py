"""rclpy helpers shared by the node tests of this folder (spinning, diagnostics, logs)."""
import threading
import time
from contextlib import contextmanager

import rclpy
from rclpy.executors import MultiThreadedExecutor


def log_of(proc):
    """Everything a NodeProcess wrote so far (also after it stopped)."""
    return proc.output()


@contextmanager
def spinning(*nodes, threads=3):
    """``nodes`` spun by a MultiThreadedExecutor on a background thread while the block
    runs (the executor is yielded); shut down at its end."""
    ex = MultiThreadedExecutor(num_threads=threads)
    for n in nodes:
        ex.add_node(n)
    threading.Thread(target=ex.spin, daemon=True).start()
    try:
        yield ex
    finally:
        ex.shutdown(timeout_sec=2.0)


def spin_until(node, cond, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.02)
        if cond():
            return True
    return cond()


def wait_diagnostics_ok(node, names, timeout=30.0):
    """Wait until every node in ``names`` reports /diagnostics level OK (inputs fresh)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    ok = set()

    def cb(msg):
        for st in msg.status:
            if st.name in names and st.level == DiagnosticStatus.OK:
                ok.add(st.name)
    sub = node.create_subscription(DiagnosticArray, '/diagnostics', cb, 10)
    try:
        return spin_until(node, lambda: ok >= set(names), timeout)
    finally:
        node.destroy_subscription(sub)

"""Helpers for tests that start node executables as real processes (no launch here).

Pure Python, no rclpy import. Used by the package tests and the cross-package tests in
test/. A node is started exactly as ``ros2 run <package> <executable>`` would start it:
from ``<install>/<package>/lib/<package>/<executable>``.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
from typing import Iterable, Sequence

__all__ = ['workspace_root', 'install_prefix', 'executable_path', 'NodeProcess',
           'ros_env', 'free_domain_id', 'wait_until', 'call_service']


def workspace_root() -> str:
    env = os.environ.get('MOSTS_ROOT')
    if env:
        return env
    here = os.path.dirname(os.path.realpath(__file__))
    return os.path.normpath(os.path.join(here, '..', '..', '..'))


def install_prefix() -> str:
    return os.environ.get('MOSTS_INSTALL', os.path.join(workspace_root(), 'install'))


def executable_path(package: str, executable: str) -> str:
    """Where `ros2 run` looks: <prefix>/lib/<package>/<executable> (isolated install)."""
    for prefix in (os.path.join(install_prefix(), package), install_prefix()):
        path = os.path.join(prefix, 'lib', package, executable)
        if os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    raise FileNotFoundError(
        f'executable {executable!r} of package {package!r} not installed under '
        f'{install_prefix()} (run make setup)')


_DOMAIN_FILE_DIR = os.path.join(tempfile.gettempdir(), 'mosts-domain-locks')


def free_domain_id(low: int = 100, high: int = 200) -> int:
    """A ROS_DOMAIN_ID no other test process on this machine holds (lock files)."""
    os.makedirs(_DOMAIN_FILE_DIR, exist_ok=True)
    for did in range(low, high):
        path = os.path.join(_DOMAIN_FILE_DIR, f'{did}.lock')
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                with open(path) as fh:
                    pid = int(fh.read().strip() or 0)
                os.kill(pid, 0)
                continue  # holder alive
            except (ValueError, ProcessLookupError, PermissionError, OSError):
                os.unlink(path)  # stale lock
                try:
                    fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                except FileExistsError:
                    continue
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        return did
    raise RuntimeError('no free ROS_DOMAIN_ID')


# The graph's Fast DDS profile (unless the environment names its own): UDP on the
# loopback interface only, no shared memory. With shared memory (Fast DDS 2.14, Jazzy) a
# process killed while another writes to it leaves its port's interprocess mutex locked,
# and each synchronous publish() to it waits ~1 s: the shift controller stalled 1-3 s in
# publish() after the plant was SIGKILLed (4 runs of 31 here, twice in CI), where it must
# command HOLD within 100 ms. The profile needs ROS_AUTOMATIC_DISCOVERY_RANGE=
# SYSTEM_DEFAULT: with LOCALHOST rmw_fastrtps installs its own shared memory + UDP pair.
DDS_PROFILE_NAME = 'fastdds_localhost_udp.xml'


def dds_profile() -> str | None:
    """The profile file: the workspace's config/ or an installed package's share."""
    for d in (os.path.join(workspace_root(), 'config'),
              os.path.join(install_prefix(), 'mosts_sim', 'share', 'mosts_sim', 'config')):
        path = os.path.join(d, DDS_PROFILE_NAME)
        if os.path.isfile(path):
            return path
    return None


def ros_env(domain_id: int, extra: dict | None = None) -> dict:
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_LOGGING_BUFFERED_STREAM'] = '0'
    # Local only: tests never talk to other machines (the profile binds to 127.0.0.1).
    profile = dds_profile()
    if not env.get('FASTRTPS_DEFAULT_PROFILES_FILE') and profile:
        env['FASTRTPS_DEFAULT_PROFILES_FILE'] = profile
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SYSTEM_DEFAULT'
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if extra:
        env.update({k: str(v) for k, v in extra.items()})
    return env


def module_ros_domain_fixture():
    """The autouse, module-scoped pytest fixture that gives each test module its own
    ROS_DOMAIN_ID (its attribute DOMAIN, from free_domain_id()) while it runs, restoring
    the previous value after it. All modules are imported at collection time, so a module
    that sets os.environ['ROS_DOMAIN_ID'] at import (or a fixture that sets it without
    restoring it) would otherwise leave its domain in force for the rclpy contexts of
    the modules after it. Used by the workspace's conftest.py and by each package's
    test/conftest.py (so `colcon test`, which runs pytest in the package, gets it too).
    """
    import pytest  # the test-only dependency stays out of the nodes' imports

    @pytest.fixture(autouse=True, scope='module')
    def _module_ros_domain(request):
        did = getattr(request.module, 'DOMAIN', None)
        if did is None:
            yield
            return
        old = os.environ.get('ROS_DOMAIN_ID')
        os.environ['ROS_DOMAIN_ID'] = str(did)
        yield
        if old is None:
            os.environ.pop('ROS_DOMAIN_ID', None)
        else:
            os.environ['ROS_DOMAIN_ID'] = old

    return _module_ros_domain


def _renice(nice: int) -> None:
    """In the child before exec: change the nice value, or say why not (stderr = log)."""
    try:
        os.nice(nice)
    except OSError as exc:
        os.write(2, f'note: nice {nice} refused ({exc.strerror}); normal priority\n'.encode())


def _set_priority(nice: int, rt_priority: int) -> None:
    """In the child before exec: the nice value and/or SCHED_FIFO priority (inherited by
    every thread the node starts), or say why not (stderr = log)."""
    if nice:
        _renice(nice)
    if rt_priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
        except OSError as exc:
            os.write(2, f'note: SCHED_FIFO {rt_priority} refused ({exc.strerror}); '
                        'normal scheduling\n'.encode())


class NodeProcess:
    """A node executable run as its own process; output goes to a log file.

    >>> p = NodeProcess('mosts_sim', 'plant', ['--ros-args', '-p', 'rate:=1000.0'],
    ...                 domain_id=did)
    >>> p.stop()   # SIGINT, then SIGTERM/SIGKILL if it does not exit
    """

    def __init__(self, package: str, executable: str, args: Sequence[str] = (),
                 domain_id: int | None = None, env: dict | None = None,
                 log_dir: str | None = None, name: str | None = None, nice: int = 0,
                 rt_priority: int = 0):
        """``nice`` != 0 runs the process at that nice value (every thread inherits it; a
        negative value needs CAP_SYS_NICE and falls back to 0, with a note in the log).
        ``rt_priority`` 1..99 runs it SCHED_FIFO at that priority (as a robot's control
        loop, e.g. ros2_control's); without the privilege: normal scheduling and a note."""
        self.package, self.executable = package, executable
        self.name = name or executable
        self.log_dir = log_dir or tempfile.mkdtemp(prefix='mosts-test-')
        self.log_path = os.path.join(self.log_dir, f'{self.name}.log')
        self._log = open(self.log_path, 'wb')
        cmd = [executable_path(package, executable), *args]
        full_env = ros_env(domain_id if domain_id is not None else 0, env)
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=full_env, start_new_session=True,
                                     preexec_fn=((lambda: _set_priority(nice, rt_priority))
                                                 if nice or rt_priority else None))

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        with open(self.log_path, 'rb') as fh:
            return fh.read().decode('utf-8', 'replace')

    def wait_for_output(self, text: str, timeout: float = 15.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if not self.alive():
                return text in self.output()
            time.sleep(0.05)
        return False

    def signal(self, sig: int) -> None:
        if self.alive():
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, timeout: float = 10.0) -> int | None:
        """Ctrl-C the node; escalate if it hangs (SIGUSR1 for a stack dump, SIGTERM,
        SIGKILL). Returns its exit code."""
        if self.alive():
            self.signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                # a node that hangs on Ctrl-C: SIGUSR1 makes the nodes that register
                # faulthandler for it write every thread's stack to their log (the others
                # it ends, as SIGTERM would)
                self.signal(signal.SIGUSR1)
                time.sleep(0.5)
                self.signal(signal.SIGTERM)
                try:
                    self.proc.wait(3.0)
                except subprocess.TimeoutExpired:
                    self.signal(signal.SIGKILL)
                    self.proc.wait(3.0)
        self._log.close()
        return self.proc.returncode

    def kill(self) -> None:
        self.signal(signal.SIGKILL)
        self.proc.wait(5.0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def stop_all(procs: Iterable[NodeProcess]) -> None:
    for p in procs:
        try:
            p.stop()
        except Exception:  # noqa: BLE001 - cleanup must go on
            pass


def which(name: str) -> str | None:
    return shutil.which(name)


def wait_until(pred, timeout: float, period: float = 0.05) -> bool:
    """Poll ``pred()`` every ``period`` s until it is true or ``timeout`` s passed; the
    last answer (checked once more at the deadline)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(period)
    return pred()


def call_service(client, request, wait, timeout: float = 30.0, attempt: float = 4.0):
    """The response of ``client`` (an rclpy Client) to ``request``, sent again when none
    came within ``attempt`` s, until ``timeout`` s; for idempotent services only.

    ``wait(pred, seconds) -> bool`` waits until ``pred()`` (spinning the client's node if
    no executor thread does). A service's response can be lost on a loaded machine:
    ``wait_for_service`` is true once the server's request reader has matched, and the
    server (rmw_fastrtps) waits only 100 ms for the client's response reader to match
    before it drops the response. A CI run lost a lifecycle get_state response that way
    (no answer in 10 s)."""
    deadline = time.monotonic() + timeout
    assert client.wait_for_service(timeout_sec=timeout), \
        f'service {client.srv_name} not available in {timeout} s'
    tries = 0
    while True:
        tries += 1
        fut = client.call_async(request)
        left = deadline - time.monotonic()
        if wait(fut.done, max(0.0, min(attempt, left))):
            return fut.result()
        client.remove_pending_request(fut)
        if time.monotonic() >= deadline:
            raise AssertionError(f'service {client.srv_name}: no response in {timeout} s '
                                 f'({tries} requests)')

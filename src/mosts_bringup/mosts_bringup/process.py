"""
Node executables started as processes, as ``ros2 run`` starts them (no launch).

Pure Python, no rclpy. The launcher (``mosts_bringup.launcher``) and the tests start
every node through :class:`NodeProcess`: ``<install>/<package>/lib/<package>/<executable>``
with the graph's environment (:func:`ros_env`).
"""
from __future__ import annotations

import os
import signal
import subprocess
import tempfile
import time
from typing import Iterable, Sequence

__all__ = ['workspace_root', 'install_prefix', 'executable_path', 'NodeProcess',
           'ros_env', 'free_domain_id', 'wait_until', 'stop_all', 'dds_profile']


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
    """Return a ROS_DOMAIN_ID no other test process on this machine holds (lock files)."""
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
# publish() after the plant was SIGKILLed, where it must
# command HOLD within 100 ms. The profile needs ROS_AUTOMATIC_DISCOVERY_RANGE=
# SYSTEM_DEFAULT: with LOCALHOST rmw_fastrtps installs its own shared memory + UDP pair.
DDS_PROFILE_NAME = 'fastdds_localhost_udp.xml'


def dds_profile() -> str | None:
    """Return the profile file: the workspace's config/ or an installed package's share."""
    for d in (os.path.join(workspace_root(), 'config'),
              os.path.join(install_prefix(), 'mosts_bringup', 'share', 'mosts_bringup', 'config')):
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


class NodeProcess:
    """
    A node executable run as its own process; output goes to a log file.

    >>> p = NodeProcess('mosts_sim', 'plant', ['--ros-args', '-p', 'rate:=1000.0'],
    ...                 domain_id=did)
    >>> p.stop()   # SIGINT, then SIGTERM/SIGKILL if it does not exit
    """

    def __init__(self, package: str, executable: str, args: Sequence[str] = (),
                 domain_id: int | None = None, env: dict | None = None,
                 log_dir: str | None = None, name: str | None = None):
        self.package, self.executable = package, executable
        self.name = name or executable
        self.log_dir = log_dir or tempfile.mkdtemp(prefix='mosts-test-')
        self.log_path = os.path.join(self.log_dir, f'{self.name}.log')
        self._log = open(self.log_path, 'wb')
        cmd = [executable_path(package, executable), *args]
        full_env = ros_env(domain_id if domain_id is not None else 0, env)
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=full_env, start_new_session=True)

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
        """
        Ctrl-C the node; escalate if it hangs (SIGUSR1 for a stack dump, SIGTERM, SIGKILL).

        Return its exit code.
        """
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


def wait_until(pred, timeout: float, period: float = 0.05) -> bool:
    """
    Poll ``pred()`` every ``period`` s until it is true or ``timeout`` s passed.

    Return the last answer (checked once more at the deadline).
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(period)
    return pred()

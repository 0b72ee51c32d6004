"""
Start, watch and stop the MOSTS graph as processes, as ``ros2 launch`` would.

The same graph as ``launch/mosts.launch.py``, from the same description
(:mod:`mosts_bringup.graph`): each node in its own process with the argv launch_ros
gives it (name, namespace, parameter files, the overrides last), so ``make demo``, the
end-to-end tests and the benchmarks run the graph a user launches. Used where
``launch`` is not installed; ``hil`` adds the MCU emulator on a pseudo-terminal in front
of the driver.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import os
import signal
import tempfile

import yaml

from . import graph
from .process import free_domain_id, NodeProcess, wait_until, workspace_root

ROOT = workspace_root()
HARDWARE = ('sim', 'hil', 'robot')


def share(package: str) -> str:
    """Return the share directory of an installed package (as FindPackageShare)."""
    from ament_index_python.packages import get_package_share_directory
    return get_package_share_directory(package)


@dataclass
class GraphOptions:
    hardware: str = 'sim'            # sim | hil (driver + MCU emulator on a pty) | robot
    port: str = ''                   # serial port for 'robot' (the pty link for 'hil')
    namespace: str = ''
    real_time_factor: float = 1.0
    use_sim_time: bool = False
    rate: float | None = None        # None: the launch argument's default
    compose: bool = True             # hardware: driver and shift controller in one process
    record: bool = True
    bag: str = ''
    log_dir: str = ''
    domain_id: int | None = None
    extra_params: dict = field(default_factory=dict)   # {'plant': {...}, ...}
    emulator_args: tuple = ()        # extra mcu_emulator options (hil)

    def __post_init__(self):
        if self.hardware not in HARDWARE:
            raise ValueError(f'hardware must be one of {HARDWARE}, got {self.hardware!r}')


class Graph:
    """The processes of one run. Use as a context manager; stop() is idempotent."""

    def __init__(self, opts: GraphOptions):
        self.opts = opts
        self.domain_id = opts.domain_id if opts.domain_id is not None else free_domain_id()
        self.log_dir = opts.log_dir or tempfile.mkdtemp(prefix='mosts-graph-')
        os.makedirs(self.log_dir, exist_ok=True)
        self.procs: dict[str, NodeProcess] = {}
        self._order: dict[str, int] = {}

    def arguments(self) -> dict:
        o = self.opts
        given = {'hardware': 'false' if o.hardware == 'sim' else 'true',
                 'namespace': o.namespace, 'use_sim_time': str(o.use_sim_time).lower(),
                 'real_time_factor': f'{o.real_time_factor:g}',
                 'record': str(o.record).lower(), 'compose': str(o.compose).lower(),
                 'bag': o.bag or os.path.join(self.log_dir, 'bag')}
        if o.hardware != 'sim':
            given['port'] = o.port or os.path.join(self.log_dir, 'mosts-mcu')
        if o.rate is not None:
            given['rate'] = f'{o.rate:g}'
        return graph.resolve(given)

    def start(self):
        args = self.arguments()
        if self.opts.hardware == 'hil':
            self._start_emulator(args['port'])
        files = graph.Files.for_args(share, args)
        for proc in graph.processes_for(args):
            path = os.path.join(self.log_dir, f'{proc.name}.overrides.yaml')
            with open(path, 'w', encoding='utf-8') as fh:
                yaml.safe_dump(proc.override_document(args['namespace'],
                                                      self.opts.extra_params), fh)
            argv = proc.argv(args['namespace'], files, path)
            self.procs[proc.name] = NodeProcess(proc.package, proc.executable, argv,
                                                domain_id=self.domain_id,
                                                log_dir=self.log_dir, name=proc.name)
            self._order[proc.name] = proc.order
        return self

    def _start_emulator(self, port: str) -> None:
        emu = ['--config', os.path.join(share('mosts_bringup'), 'config', 'mcu_emulator.yaml'),
               '--driver-config', os.path.join(share('mosts_bringup'), 'config', 'driver.yaml'),
               '--port', port, *self.opts.emulator_args]
        self.procs['mcu_emulator'] = NodeProcess('mosts_sim', 'mcu_emulator', emu,
                                                 domain_id=self.domain_id,
                                                 log_dir=self.log_dir, name='mcu_emulator')
        self._order['mcu_emulator'] = 6
        # the emulator creates the pty (and its symlink) as it starts
        if not wait_until(lambda: os.path.exists(port), 20.0):
            raise RuntimeError(f'MCU emulator did not create {port}')

    # -- supervision -----------------------------------------------------------------
    def dead(self) -> dict[str, int]:
        return {n: p.proc.returncode for n, p in self.procs.items() if not p.alive()}

    def stop(self, timeout: float = 15.0) -> dict[str, int | None]:
        """Ctrl-C every process: the deciders first, the recorder last (it sees the end)."""
        return {n: self.procs[n].stop(timeout)
                for n in sorted(self.procs, key=lambda n: self._order.get(n, 0))}

    def logs(self) -> str:
        return '\n'.join(f'===== {n} ({p.log_path}) =====\n{p.output()[-4000:]}'
                         for n, p in self.procs.items())

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def install_signal_handlers(on_signal):
    """
    Install handlers: SIGINT/SIGTERM -> on_signal() once, a second one raises KeyboardInterrupt.

    The demo's on_signal() cancels the goal and stops the graph.
    """
    state = {'hit': False}

    def handler(signum, frame):
        if not state['hit']:
            state['hit'] = True
            on_signal(signum)
        else:
            raise KeyboardInterrupt
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return state

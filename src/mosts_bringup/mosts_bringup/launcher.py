"""Start, watch and stop the MOSTS node graph as separate processes (no launch here).

Used by `make demo` (tools/demo.py) and by the end-to-end tests in test/. It starts the
same executables `ros2 run` would, with the same parameter files `ros2 launch
mosts_sim mosts.launch.py` passes, each in its own process and process group, so a
test or the demo can kill one of them, and Ctrl-C stops all of them.
"""
from __future__ import annotations

import os
import signal
import tempfile
from dataclasses import dataclass, field

from .process import NodeProcess, free_domain_id, wait_until, workspace_root

ROOT = workspace_root()

CONFIG = os.path.join(ROOT, 'config')


def cfg(name: str) -> str:
    return os.path.join(CONFIG, name)


def ros_args(*param_files: str, params: dict | None = None, remaps: dict | None = None,
             node: str = ''):
    """--ros-args for a node; `params` become node-specific `-p node:name:=value`, which
    override the node's section of a parameter file (a plain `-p` would lose to it)."""
    args = ['--ros-args']
    prefix = f'{node}:' if node else ''
    for f in param_files:
        if os.path.isfile(f):
            args += ['--params-file', f]
    for k, v in (params or {}).items():
        if isinstance(v, bool):
            v = 'true' if v else 'false'
        args += ['-p', f'{prefix}{k}:={v}']
    for k, v in (remaps or {}).items():
        args += ['-r', f'{k}:={v}']
    return args


@dataclass
class GraphOptions:
    hardware: str = 'sim'            # 'sim' | 'hil' (driver + MCU emulator on a pty) | 'robot'
    port: str = ''                   # serial port for 'robot' (and the pty link for 'hil')
    real_time_factor: float = 1.0
    use_sim_time: bool = False
    control_rate: float = 1000.0
    executor: str | None = None
    record: bool = True
    bag: str = ''
    log_dir: str = ''
    domain_id: int | None = None
    extra_params: dict = field(default_factory=dict)   # {'plant': {...}, ...}


class Graph:
    """The processes of one run. Use as a context manager; stop() is idempotent."""

    ORDER_STOP = ['variator_planner', 'pivot_sequencer', 'shift_controller', 'driver',
                  'mcu_emulator', 'plant', 'recorder']

    def __init__(self, opts: GraphOptions):
        self.opts = opts
        self.domain_id = opts.domain_id if opts.domain_id is not None else free_domain_id()
        self.log_dir = opts.log_dir or tempfile.mkdtemp(prefix='mosts-graph-')
        os.makedirs(self.log_dir, exist_ok=True)
        self.procs: dict[str, NodeProcess] = {}

    # -- processes -------------------------------------------------------------------
    def _extra(self, name):
        return dict(self.opts.extra_params.get(name, {}))

    def _start(self, name, package, executable, args):
        env = None
        if self.opts.executor is not None:
            from scvt_ros.spin import EXECUTOR_ENV   # (imports rclpy)
            env = {EXECUTOR_ENV: self.opts.executor}
        self.procs[name] = NodeProcess(
            package, executable, args, domain_id=self.domain_id, log_dir=self.log_dir,
            name=name, env=env)
        return self.procs[name]

    def start_hardware_interface(self):
        o = self.opts
        phys = cfg('mosts.yaml')
        if o.hardware == 'sim':
            self._start('plant', 'mosts_sim', 'plant', ros_args(
                phys, cfg('plant.yaml'), node='plant',
                params={'publish_clock': o.use_sim_time, 'real_time_factor': o.real_time_factor,
                        **self._extra('plant')}))
        elif o.hardware in ('hil', 'robot'):
            port = o.port or os.path.join(self.log_dir, 'mosts-mcu')
            if o.hardware == 'hil':
                emu = ['--config', cfg('mcu_emulator.yaml'), '--driver-config', cfg('driver.yaml'),
                       '--port', port]
                for k, v in self._extra('mcu_emulator').items():
                    emu += [f'--{k.replace("_", "-")}', str(v)]
                self._start('mcu_emulator', 'mosts_sim', 'mcu_emulator', emu)
                # the emulator creates the pty (and its symlink) as it starts; the driver's
                # configure transition checks the port once
                if not wait_until(lambda: os.path.exists(port), 20.0):
                    raise RuntimeError(f'MCU emulator did not create {port}')
            self._start('driver', 'mosts_driver', 'driver', ros_args(
                phys, cfg('driver.yaml'), node='driver',
                params={'port': port, 'autostart': True, **self._extra('driver')}))
        else:
            raise ValueError(f'unknown hardware option {o.hardware!r}')

    def start_deciders(self):
        o = self.opts
        phys = cfg('mosts.yaml')
        st = {'use_sim_time': o.use_sim_time}
        self._start('shift_controller', 'scvt_control', 'shift_controller', ros_args(
            phys, cfg('shift_controller.yaml'), node='shift_controller',
            params={**st, 'rate': o.control_rate, **self._extra('shift_controller')}))
        self._start('pivot_sequencer', 'scvt_control', 'pivot_sequencer', ros_args(
            phys, cfg('pivot_sequencer.yaml'), node='pivot_sequencer', params={**st, **self._extra('pivot_sequencer')}))
        self._start('variator_planner', 'scvt_control', 'variator_planner', ros_args(
            phys, cfg('variator_planner.yaml'), node='variator_planner', params={**st, **self._extra('variator_planner')}))

    def start_recorder(self):
        o = self.opts
        bag = o.bag or os.path.join(self.log_dir, 'bag')
        self._start('recorder', 'mosts_analysis', 'recorder', ros_args(
            cfg('recorder.yaml'), node='recorder',
            params={'use_sim_time': o.use_sim_time, 'output': bag, **self._extra('recorder')}))
        return bag

    def start(self):
        if self.opts.record:
            self.start_recorder()
        self.start_hardware_interface()
        self.start_deciders()
        return self

    # -- supervision -----------------------------------------------------------------
    def dead(self) -> dict[str, int]:
        return {n: p.proc.returncode for n, p in self.procs.items() if not p.alive()}

    def stop(self, timeout: float = 15.0) -> dict[str, int | None]:
        """Ctrl-C every process in order (recorder last, so it sees the end)."""
        codes = {}
        names = [n for n in self.ORDER_STOP if n in self.procs] + \
                [n for n in self.procs if n not in self.ORDER_STOP]
        for n in names:
            codes[n] = self.procs[n].stop(timeout)
        return codes

    def logs(self) -> str:
        out = []
        for n, p in self.procs.items():
            out.append(f'===== {n} ({p.log_path}) =====\n{p.output()[-4000:]}')
        return '\n'.join(out)

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def install_signal_handlers(on_signal):
    """SIGINT/SIGTERM → on_signal() once (the demo cancels the goal and stops the graph)."""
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

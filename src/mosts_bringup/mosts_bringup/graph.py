"""
The MOSTS graph as data: the launch arguments, the nodes and what each gets.

Pure Python (no launch, no rclpy). Both front ends build the graph from here:
``launch/mosts.launch.py`` (launch_ros ``Node`` actions) and
:mod:`mosts_bringup.launcher` (processes, for ``make demo`` and the tests), so the node
list, the parameter files and the overrides have one owner.

Parameters of a node, in this order (rcl applies the sections in the order they first
appear, later over earlier): the physical parameters (``/**`` of config/mosts.yaml, or
``params_file``), the node's own file (section ``/**/<node>``, so it also applies in a
namespace), then the overrides that come from launch arguments, under the node's fully
qualified name: the last section to appear, so a launch argument always wins. This is
how launch_ros files a ``parameters=[..., {dict}]`` entry of a node whose name and
namespace are both given (:func:`launch_ros_argv`).
"""
from __future__ import annotations

from dataclasses import dataclass
import os
import re
from typing import Callable, Mapping

__all__ = ['Argument', 'ARGUMENTS', 'NodeSpec', 'NODES', 'HostSpec', 'HOSTS', 'Process',
           'GraphError', 'resolve', 'nodes_for', 'processes_for', 'fully_qualified',
           'launch_ros_argv', 'override_document', 'validate_namespace', 'PHYSICAL_FILE']

PHYSICAL_FILE = ('scvt_core', 'mosts.yaml')     # (package share, file under config/)
TRUE = ('true', '1', 'yes', 'on')


class GraphError(ValueError):
    """A launch argument is unknown or invalid; the message says which and why."""


@dataclass(frozen=True)
class Argument:
    default: str
    description: str
    choices: tuple = ()


ARGUMENTS: dict = {
    'hardware': Argument('false', 'true: the hardware driver on the serial port; false: the '
                         'simulated plant', ('true', 'false')),
    'port': Argument('/dev/ttyACM0', 'serial port of the robot microcontroller '
                     '(hardware:=true)'),
    'namespace': Argument('', 'namespace of the whole graph (relative names follow it)'),
    'use_sim_time': Argument('false', 'the plant publishes /clock and every node follows it '
                             '(simulation only)', ('true', 'false')),
    'params_file': Argument('', 'physical parameters (ROS 2 parameter file, /** section); '
                            'empty: config/mosts.yaml of scvt_core'),
    'rate': Argument('250.0', 'shift-loop rate the controller expects of the hardware state '
                     '[Hz]'),
    'real_time_factor': Argument('1.0', 'simulation speed as a multiple of real time'),
    'publish_tf': Argument('true', 'the hardware interface broadcasts odom -> base_link',
                           ('true', 'false')),
    'record': Argument('false', 'record the run to a rosbag2 (MCAP) bag', ('true', 'false')),
    'bag': Argument('mosts_bag', 'output bag directory for record:=true'),
    'mission': Argument('', 'mission YAML to send to follow_mission once the graph is up'),
    'compose': Argument('true', 'the hardware interface (driver or plant) and the shift '
                        'controller in one process (control_host, sim_control_host), the '
                        "shift step in the interface's tick",
                        ('true', 'false')),
    'loopback_udp': Argument('true', 'Fast DDS over UDP on 127.0.0.1, no shared memory '
                             '(config/fastdds_localhost_udp.xml)', ('true', 'false')),
}


def _flag(args: Mapping[str, str], name: str) -> bool:
    return str(args[name]).strip().lower() in TRUE


def _float(args: Mapping[str, str], name: str, lo: float, hi: float) -> float:
    try:
        v = float(args[name])
    except ValueError:
        raise GraphError(f'{name}:={args[name]!r} is not a number') from None
    if not lo <= v <= hi:
        raise GraphError(f'{name}:={v:g} outside [{lo:g}, {hi:g}]')
    return v


@dataclass(frozen=True)
class NodeSpec:
    """
    One node of the graph.

    ``config``: its file under config/ (mosts_bringup share); ``physical``: it takes the
    physical parameters; ``when``: started only if it gives True; ``overrides``: its
    parameters from the launch arguments.
    """

    name: str
    package: str
    executable: str
    config: str = ''
    hardware_config: str = ''            # taken after ``config`` with hardware:=true
    physical: bool = True
    lifecycle: bool = False
    when: Callable[[Mapping[str, str]], bool] = lambda a: True
    overrides: Callable[[Mapping[str, str]], dict] = lambda a: {}
    order: int = 0                       # stop order: lower first


def _sim_time(a) -> dict:
    return {'use_sim_time': _flag(a, 'use_sim_time') and not _flag(a, 'hardware')}


NODES: tuple = (
    NodeSpec('recorder', 'mosts_analysis', 'recorder', 'recorder.yaml', physical=False,
             when=lambda a: _flag(a, 'record'), order=9,
             overrides=lambda a: {**_sim_time(a), 'output': a['bag']}),
    NodeSpec('plant', 'mosts_sim', 'plant', 'plant.yaml', order=5,
             when=lambda a: not _flag(a, 'hardware'),
             overrides=lambda a: {'use_sim_time': False,
                                  'publish_clock': _flag(a, 'use_sim_time'),
                                  'real_time_factor': _float(a, 'real_time_factor', 0.01, 1000),
                                  'publish_tf': _flag(a, 'publish_tf')}),
    NodeSpec('driver', 'mosts_driver', 'driver', 'driver.yaml', lifecycle=True, order=4,
             when=lambda a: _flag(a, 'hardware'),
             overrides=lambda a: {'port': a['port'], 'autostart': True,
                                  'publish_tf': _flag(a, 'publish_tf')}),
    NodeSpec('shift_controller', 'scvt_control', 'shift_controller', 'shift_controller.yaml',
             hardware_config='shift_controller.hardware.yaml', order=3,
             overrides=lambda a: {**_sim_time(a), 'rate': _float(a, 'rate', 10.0, 5000.0)}),
    NodeSpec('pivot_sequencer', 'scvt_control', 'pivot_sequencer', 'pivot_sequencer.yaml',
             order=2, overrides=_sim_time),
    NodeSpec('variator_planner', 'scvt_control', 'variator_planner', 'variator_planner.yaml',
             order=1, overrides=_sim_time),
)


@dataclass(frozen=True)
class HostSpec:
    """
    Nodes of the graph in one process, created by the package's ``executable``.

    It is started without a name: a ``__node`` remap applies to every node of a process
    and would give them all one name.
    """

    name: str                            # of the process (logs, supervision)
    package: str
    executable: str
    nodes: tuple                         # NodeSpec names, in the process's stop order
    when: Callable[[Mapping[str, str]], bool] = lambda a: True


HOSTS: tuple = (
    HostSpec('control_host', 'mosts_bringup', 'control_host', ('shift_controller', 'driver'),
             when=lambda a: _flag(a, 'hardware') and _flag(a, 'compose')),
    HostSpec('sim_control_host', 'mosts_bringup', 'sim_control_host',
             ('shift_controller', 'plant'),
             when=lambda a: not _flag(a, 'hardware') and _flag(a, 'compose')),
)


@dataclass(frozen=True)
class Process:
    """
    One process of the graph: one node, or the nodes of a host.

    ``nodes`` is [(NodeSpec, overrides)].
    """

    name: str
    package: str
    executable: str
    nodes: tuple
    host: bool = False

    @property
    def order(self) -> int:
        return min(spec.order for spec, _ in self.nodes)

    def params_files(self, files: 'Files') -> list:
        """Return the parameter files, in order: each node's, the first time each appears."""
        out: list = []
        for spec, _ in self.nodes:
            out += [f for f in files.of(spec) if f not in out]
        return out

    def override_document(self, namespace: str, extra: Mapping | None = None) -> dict:
        """
        Return the launch arguments' overrides as a parameter file, each node's section.

        Each node's overrides (and ``extra[node]``) go under its full name, the last
        section to appear in its files, so they win. A one-node process gets them as
        launch_ros files its ``parameters`` dict; a host gets them from a file, because
        launch_ros files a dict of an unnamed process under ``/**``, a section that
        first appears in config/mosts.yaml and so loses to the nodes' own sections.
        """
        extra = extra or {}
        doc: dict = {}
        for spec, ov in self.nodes:
            doc.update(override_document(namespace, spec, {**ov, **extra.get(spec.name, {})}))
        return doc

    def argv(self, namespace: str, files: 'Files', overrides_file: str | None) -> list:
        """Return the ``--ros-args`` launch_ros gives the process."""
        if not self.host:
            return launch_ros_argv(self.nodes[0][0], namespace, self.params_files(files),
                                   overrides_file)
        argv = ['--ros-args', '-r', f'__ns:={namespace}']
        for f in self.params_files(files):
            argv += ['--params-file', f]
        if overrides_file:
            argv += ['--params-file', overrides_file]
        return argv


def processes_for(args: Mapping[str, str]) -> list:
    """
    Return the processes of the graph for resolved arguments, in the order of NODES.

    A host takes the place of its first node.
    """
    nodes = {spec.name: (spec, ov) for spec, ov in nodes_for(args)}
    hosts = [h for h in HOSTS if h.when(args) and all(n in nodes for n in h.nodes)]
    hosted = {n: h for h in hosts for n in h.nodes}
    out, started = [], set()
    for name, (spec, ov) in nodes.items():
        h = hosted.get(name)
        if h is None:
            out.append(Process(spec.name, spec.package, spec.executable, ((spec, ov),)))
        elif h.name not in started:
            started.add(h.name)
            out.append(Process(h.name, h.package, h.executable,
                               tuple(nodes[n] for n in h.nodes), host=True))
    return out


_NS_TOKEN = re.compile(r'^[A-Za-z_][A-Za-z0-9_]*$')


def validate_namespace(ns: str) -> str:
    """
    Return the absolute form of a graph namespace ('' -> '/').

    An invalid namespace raises GraphError with the rule it breaks (rcl's: tokens of
    letters, digits and underscores, not starting with a digit, separated by single
    slashes).
    """
    ns = ns.strip()
    if ns in ('', '/'):
        return '/'
    body = ns[1:] if ns.startswith('/') else ns
    if body.endswith('/'):
        raise GraphError(f'namespace {ns!r} must not end with a slash')
    for token in body.split('/'):
        if not _NS_TOKEN.match(token):
            raise GraphError(f'namespace {ns!r}: {token!r} is not a valid name (letters, '
                             'digits and underscores, not starting with a digit)')
    return '/' + body


def resolve(given: Mapping[str, str]) -> dict:
    """
    Return every launch argument's value (given, else its default), checked.

    An unknown name, a value outside its choices or an invalid namespace raise GraphError.
    """
    unknown = sorted(set(given) - set(ARGUMENTS))
    if unknown:
        raise GraphError(f'unknown launch argument(s) {", ".join(unknown)}; known: '
                         f'{", ".join(ARGUMENTS)}')
    args = {k: str(given.get(k, a.default)) for k, a in ARGUMENTS.items()}
    for k, a in ARGUMENTS.items():
        if a.choices and args[k].strip().lower() not in a.choices:
            raise GraphError(f'{k}:={args[k]!r} must be one of {", ".join(a.choices)}')
    args['namespace'] = validate_namespace(args['namespace'])
    return args


def nodes_for(args: Mapping[str, str]) -> list:
    """
    Return the nodes of the graph for resolved arguments, each with its overrides.

    The list is [(NodeSpec, overrides)].
    """
    return [(spec, spec.overrides(args)) for spec in NODES if spec.when(args)]


def fully_qualified(namespace: str, name: str) -> str:
    return f'{namespace.rstrip("/")}/{name}'


def override_document(namespace: str, spec: NodeSpec, overrides: Mapping) -> dict:
    """
    Return the parameter-file document of a node's overrides, under its full name.

    This is how launch_ros writes a ``parameters`` dict of a node with name and namespace.
    """
    return {fully_qualified(namespace, spec.name): {'ros__parameters': dict(overrides)}}


def launch_ros_argv(spec: NodeSpec, namespace: str, params_files: list,
                    overrides_file: str | None) -> list:
    """
    Return the ``--ros-args`` launch_ros gives the node; the executable path goes in front.

    They are the name, the namespace, the parameter files in order and the overrides file
    last.
    """
    argv = ['--ros-args', '-r', f'__node:={spec.name}', '-r', f'__ns:={namespace}']
    for f in params_files:
        argv += ['--params-file', f]
    if overrides_file:
        argv += ['--params-file', overrides_file]
    return argv


@dataclass
class Files:
    """
    Where a front end finds the parameter files.

    ``share(package)`` returns the package's share directory.
    """

    share: Callable[[str], str]
    physical: str = ''                   # params_file, if given
    hardware: bool = False               # hardware:=true: the nodes' hardware files too

    @classmethod
    def for_args(cls, share: Callable[[str], str], args: Mapping[str, str]) -> 'Files':
        """Return the files of a graph with resolved launch arguments ``args``."""
        return cls(share=share, physical=args['params_file'], hardware=_flag(args, 'hardware'))

    def physical_file(self) -> str:
        """Return the physical parameters: ``params_file``, else config/mosts.yaml of scvt_core."""
        return self.physical or os.path.join(self.share(PHYSICAL_FILE[0]), 'config',
                                             PHYSICAL_FILE[1])

    def of(self, spec: NodeSpec) -> list:
        """Return the parameter files of a node, in the order it takes them."""
        out = [self.physical_file()] if spec.physical else []
        for name in (spec.config, spec.hardware_config if self.hardware else ''):
            if name:
                out.append(os.path.join(self.share('mosts_bringup'), 'config', name))
        return out

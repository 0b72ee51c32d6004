"""
mcu_emulator: the robot's microcontroller on a pseudo-terminal.

For driver tests and hardware-in-the-loop runs.

  mcu_emulator --port /tmp/mosts_mcu [--config config/mcu_emulator.yaml]
               [--driver-config config/driver.yaml] [--control /tmp/mosts_mcu.ctl]
               [--boot-delay 2.0] [--telemetry-rate 1000] ...

Settings: the ``mcu_emulator: ros__parameters:`` section of ``--config`` (default
config/mcu_emulator.yaml), then the command-line options. The sensor calibration is the
driver's (``driver: ros__parameters: calibration:`` of config/driver.yaml): both ends of
the emulated link share one table. Fault knobs at run time: the control socket
(mosts_sim.mcu.port).
"""
from __future__ import annotations

import argparse
import math
import os
import signal
import sys

from mosts_driver import protocol as P
from mosts_driver.conversion import Calibration
from scvt_core import params as mosts_params

from .emulator import EmulatorOptions, make_plant, McuEmulator
from .port import EmulatorRunner

__all__ = ['main', 'load_settings', 'load_calibration', 'build_arg_parser', 'DEFAULTS']

# the settings and their defaults (config/mcu_emulator.yaml has them with their reasons)
DEFAULTS = {'port': '/tmp/mosts_mcu', 'control': '', 'telemetry_rate': 1000.0,
            'protocol_version': P.PROTOCOL_VERSION, 'firmware_version': 0x0100,
            'boot_delay': 0.0, 'encoder_offset': 0, 'plant': 'sim', 'seed': 1,
            'max_catch_up': 50}


class ConfigError(ValueError):
    """A settings file or value is invalid; the message names it."""


def _section(path: str, node: str) -> dict:
    """``<node>: ros__parameters:`` of a ROS 2 parameter file."""
    try:
        return mosts_params.parameter_section(path, node)
    except mosts_params.ParameterError as exc:
        raise ConfigError(str(exc)) from None


def load_settings(path: str | None, overrides: dict) -> dict:
    """DEFAULTS, then the file's section, then ``overrides`` (None = not given)."""
    conf = dict(DEFAULTS)
    if path is not None:
        section = _section(path, 'mcu_emulator')
        unknown = sorted(set(section) - set(DEFAULTS))
        if unknown:
            raise ConfigError(f'{path}: unknown settings {unknown}; known: {sorted(DEFAULTS)}')
        conf.update(section)
    conf.update({k: v for k, v in overrides.items() if v is not None})
    for k, default in DEFAULTS.items():
        v = conf[k]
        if isinstance(default, str):
            ok = isinstance(v, str)
        elif isinstance(default, int):
            ok = isinstance(v, int) and not isinstance(v, bool)
        else:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        if not ok:
            raise ConfigError(f'{k} must be a {type(default).__name__}, got {v!r}')
    if not 1.0 <= conf['telemetry_rate'] <= 5000.0:
        raise ConfigError(f"telemetry_rate {conf['telemetry_rate']} outside [1, 5000] Hz")
    if not 1 <= conf['max_catch_up'] <= 10000:
        raise ConfigError(f"max_catch_up {conf['max_catch_up']} outside [1, 10000] steps")
    if conf['boot_delay'] < 0.0:
        raise ConfigError(f"boot_delay {conf['boot_delay']} must be >= 0 s")
    if conf['plant'] not in ('sim', 'kinematic'):
        raise ConfigError(f"plant must be 'sim' or 'kinematic', got {conf['plant']!r}")
    if not conf['port'].strip():
        raise ConfigError('port must not be empty')
    return conf


def load_calibration(driver_config: str) -> Calibration:
    """Return the driver's calibration (config/driver.yaml): both ends share one table."""
    cal = _section(driver_config, 'driver').get('calibration', {})
    if not isinstance(cal, dict):
        raise ConfigError(f'{driver_config}: driver calibration is not a mapping')
    return Calibration.from_flat({'calibration.' + k: v for k, v in cal.items()})


def _default_config_dir() -> str:
    root = os.environ.get('MOSTS_ROOT')
    if root:
        return os.path.join(root, 'config')
    here = os.path.dirname(os.path.realpath(__file__))
    return os.path.normpath(os.path.join(here, '..', '..', '..', '..', 'config'))


def build_arg_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='mcu_emulator', description=__doc__.strip().split('\n')[0])
    ap.add_argument('--config', help='config/mcu_emulator.yaml (mcu_emulator: ros__parameters:)')
    ap.add_argument('--driver-config', help='config/driver.yaml (calibration table)')
    ap.add_argument('--port', help='symlink path of the pty slave')
    ap.add_argument('--control', help='Unix datagram control socket path')
    ap.add_argument('--telemetry-rate', type=float, dest='telemetry_rate', help='[Hz]')
    ap.add_argument('--protocol-version', type=int, dest='protocol_version')
    ap.add_argument('--firmware-version', type=int, dest='firmware_version')
    ap.add_argument('--boot-delay', type=float, dest='boot_delay',
                    help='silent seconds before the HELLO')
    ap.add_argument('--encoder-offset', type=int, dest='encoder_offset')
    ap.add_argument('--plant', choices=('sim', 'kinematic'))
    ap.add_argument('--seed', type=int)
    ap.add_argument('--max-catch-up', type=int, dest='max_catch_up',
                    help='plant steps run at most per loop after a stall (the rest is skipped)')
    return ap


def main(args=None) -> int:
    argv = sys.argv[1:] if args is None else list(args)
    if '--ros-args' in argv:            # tolerate being started like a node
        argv = argv[:argv.index('--ros-args')]
    ns = build_arg_parser().parse_args(argv)
    cfg_dir = _default_config_dir()
    default_cfg = os.path.join(cfg_dir, 'mcu_emulator.yaml')
    cfg_path = ns.config or (default_cfg if os.path.isfile(default_cfg) else None)
    try:
        conf = load_settings(cfg_path, {k: getattr(ns, k) for k in DEFAULTS})
        cal = load_calibration(ns.driver_config or os.path.join(cfg_dir, 'driver.yaml'))
        plant = make_plant(conf['plant'])
    except (ValueError, OSError) as exc:   # one clear line instead of a traceback
        print(f'mcu_emulator: {exc}', file=sys.stderr)
        return 2
    opt = EmulatorOptions(telemetry_period=1.0 / float(conf['telemetry_rate']),
                          protocol_version=conf['protocol_version'],
                          firmware_version=conf['firmware_version'],
                          boot_delay=float(conf['boot_delay']),
                          encoder_offset=conf['encoder_offset'], seed=conf['seed'],
                          max_catch_up=conf['max_catch_up'])
    runner = EmulatorRunner(McuEmulator(plant, cal, opt), conf['port'], conf['control'] or None)

    def _stop(signum, frame):
        runner.stopping = True
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    print(f"mcu_emulator: port {conf['port']}, telemetry {conf['telemetry_rate']:g} Hz, "
          f'protocol v{opt.protocol_version}, boot delay {opt.boot_delay:g} s', flush=True)
    try:
        runner.run_forever()
    except OSError as exc:
        print(f'mcu_emulator: {exc}', file=sys.stderr)
        return 2
    print('mcu_emulator: stopped', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())

# noqa: A005 - mosts_analysis.bag.types, the bags' message types (not the stdlib types module)
"""
Type definitions for bags: the Jazzy standard types plus scvt_msgs, for rosbags.

Pure Python (rosbags.typesys), no rclpy. The scvt_msgs ``.msg`` files are read from the
source tree (``src/scvt_msgs/msg``) or from an installed ``share/scvt_msgs/msg`` on
AMENT_PREFIX_PATH, so the recorder can embed full message definitions (ros2msg with
dependencies) in every bag and readers need no type registration.
"""
from __future__ import annotations

import os
from pathlib import Path

from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores

__all__ = ['scvt_msg_dir', 'scvt_types', 'make_typestore', 'types_from_schema',
           'find_msg_file', 'ensure_type', 'IDL_SEP']

IDL_SEP = '=' * 80 + '\n'


def _candidate_share_dirs(package: str):
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            yield Path(prefix) / 'share' / package
            yield Path(prefix) / package / 'share' / package


def scvt_msg_dir() -> Path:
    """Directory holding scvt_msgs/*.msg (source tree first, then installed share)."""
    here = Path(__file__).resolve()
    roots = []
    if os.environ.get('MOSTS_ROOT'):
        roots.append(Path(os.environ['MOSTS_ROOT']) / 'src' / 'scvt_msgs' / 'msg')
    roots.append(here.parents[3] / 'scvt_msgs' / 'msg')       # src/<pkg>/<pkg>/bag -> src
    roots.extend(d / 'msg' for d in _candidate_share_dirs('scvt_msgs'))
    for d in roots:
        if d.is_dir() and any(d.glob('*.msg')):
            return d
    raise FileNotFoundError('scvt_msgs message definitions not found (src/scvt_msgs/msg '
                            'or share/scvt_msgs/msg on AMENT_PREFIX_PATH)')


def scvt_types() -> dict:
    """Return the rosbags Typesdict of every scvt_msgs message."""
    typs: dict = {}
    for f in sorted(scvt_msg_dir().glob('*.msg')):
        typs.update(get_types_from_msg(f.read_text(), f'scvt_msgs/msg/{f.stem}'))
    return typs


def make_typestore():
    """Jazzy typestore with the scvt_msgs types registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(scvt_types())
    return store


def find_msg_file(msgtype: str) -> Path | None:
    """``pkg/msg/Name`` -> an installed ``share/pkg/msg/Name.msg`` on AMENT_PREFIX_PATH."""
    parts = msgtype.split('/')
    if len(parts) != 3:
        return None
    pkg, kind, name = parts
    for d in _candidate_share_dirs(pkg):
        f = d / kind / f'{name}.msg'
        if f.is_file():
            return f
    return None


def ensure_type(store, msgtype: str) -> bool:
    """Make sure ``msgtype`` is known to ``store`` (load its .msg if installed)."""
    if msgtype in store.fielddefs:
        return True
    f = find_msg_file(msgtype)
    if f is None:
        return False
    try:
        store.register(get_types_from_msg(f.read_text(), msgtype))
    except Exception:  # noqa: BLE001 - unknown dependency or syntax: not recordable
        return False
    # dependencies must be known too
    try:
        store.generate_msgdef(msgtype, ros_version=2)
    except Exception:  # noqa: BLE001
        return False
    return True


def types_from_schema(msgtype: str, encoding: str, data: str) -> dict:
    """
    Typesdict from a bag's embedded definition (ros2msg with deps, or ros2idl).

    Raises ValueError naming the type when the definition cannot be parsed.
    """
    try:
        if encoding == 'ros2msg':
            return dict(get_types_from_msg(data, msgtype))
        if encoding == 'ros2idl':
            typs: dict = {}
            if data.startswith(IDL_SEP + 'IDL: '):
                for part in data.split(IDL_SEP)[1:]:
                    _hdr, idl = part.split('\n', 1)
                    typs.update(get_types_from_idl(idl))
            else:
                typs.update(get_types_from_idl(data))
            return typs
    except Exception as exc:  # noqa: BLE001 - any parser error -> one clear reason
        raise ValueError(f'definition of {msgtype} ({encoding}) cannot be parsed: '
                         f'{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}'
                         ) from None
    raise ValueError(f'definition of {msgtype}: unsupported encoding {encoding!r}')

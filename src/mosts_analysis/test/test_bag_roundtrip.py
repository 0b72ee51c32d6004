"""
Bags from the recorder core are read by our account, rosbags and the mcap readers.

The readers: our account, rosbags' AnyReader (no type registration) and the independent
mcap + mcap-ros2-support readers (CRC validated). Also the crash safety of the flush and the
salvage command.
"""
from importlib.metadata import version
import os
from pathlib import Path
import shutil
import subprocess
import sys
import textwrap

from mosts_analysis.bag.salvage import main as salvage_main, salvage
from mosts_analysis.bag.storage import open_bag
from mosts_analysis.bag.synth import SyntheticRun, write_synthetic_bag
from mosts_analysis.bag.types import make_typestore
from mosts_analysis.bag.writer import BagRecorder, check_rosbags_internals, PINNED_ROSBAGS
import numpy as np
import pytest


@pytest.fixture(scope='module')
def store():
    return make_typestore()


@pytest.fixture(scope='module')
def recorded(tmp_path_factory, store):
    path = tmp_path_factory.mktemp('rt') / 'run'
    run = write_synthetic_bag(path, SyntheticRun(duration=3.0, segment_times=(0.0, 1.0, 2.0)),
                              store=store)
    return path, run


def test_rosbags_internals_of_the_pinned_version():
    assert version('rosbags') == PINNED_ROSBAGS
    check_rosbags_internals()


def test_anyreader_without_type_registration(recorded):
    from rosbags.highlevel import AnyReader
    path, run = recorded
    with AnyReader([Path(path)]) as reader:       # no default_typestore: bag's own defs
        conns = [c for c in reader.connections if c.topic == '/motor/state']
        cur = [reader.deserialize(raw, c.msgtype).armature_current
               for c, _t, raw in reader.messages(connections=conns)]
        assert {c.msgtype for c in reader.connections} >= {
            'scvt_msgs/msg/MotorState', 'scvt_msgs/msg/ScvtState',
            'scvt_msgs/msg/MissionState', 'nav_msgs/msg/Odometry'}
    assert np.allclose(cur, run.current(run.t), rtol=0, atol=0)


def test_mcap_reader_with_crc_validation(recorded):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path, run = recorded
    mcaps = list(Path(path).glob('*.mcap'))
    assert len(mcaps) == 1
    with open(mcaps[0], 'rb') as fh:
        reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count == open_bag(path).message_count
        volts = []
        labels = set()
        for _schema, channel, _msg, ros in reader.iter_decoded_messages():
            if channel.topic == '/motor/state':
                volts.append(ros.armature_voltage)
            elif channel.topic == '/mission/state':
                labels.add(ros.segment_label)
    assert np.array_equal(volts, run.voltage(run.t))
    assert labels == {'segment 0', 'segment 1', 'segment 2'}
    with open(mcaps[0], 'rb') as fh:          # chunk compression as specified
        reader = make_reader(fh)
        assert {c.compression for c in reader.get_summary().chunk_indexes} == {'zstd'}
    import yaml
    meta = yaml.safe_load(
        (Path(path) / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    for e in meta['topics_with_message_count']:
        assert e['topic_metadata']['type_description_hash'].startswith('RIHS01_')


def test_type_hashes_match_the_ros_build(store):
    """The hashes embedded by the recorder equal those rosidl generated at build time."""
    import json
    from mosts_testing import install_prefix
    share = Path(install_prefix()) / 'scvt_msgs' / 'share' / 'scvt_msgs' / 'msg'
    if not share.is_dir():
        pytest.skip('scvt_msgs not installed')
    for js in sorted(share.glob('*.json')):
        typ = f'scvt_msgs/msg/{js.stem}'
        doc = json.loads(js.read_text())
        want = [h['hash_string'] for h in doc['type_hashes'] if h['type_name'] == typ][0]
        assert store.hash_rihs01(typ) == want, typ


_CRASH = textwrap.dedent("""
    import os, signal, sys
    from mosts_analysis.bag.writer import BagRecorder
    from mosts_analysis.bag.types import make_typestore
    store = make_typestore()
    M = store.types['scvt_msgs/msg/MotorState']
    H = store.types['std_msgs/msg/Header']; T = store.types['builtin_interfaces/msg/Time']
    rec = BagRecorder(sys.argv[1], storage=sys.argv[2],
                      compression='zstd' if sys.argv[2] == 'mcap' else 'none')
    h = rec.add_topic('/motor/state', 'scvt_msgs/msg/MotorState')
    n_flushed, n_after = int(sys.argv[3]), int(sys.argv[4])
    for k in range(n_flushed + n_after):
        if k == n_flushed:
            rec.flush()
        rec.write(h, 10**18 + k * 10**6, store.serialize_cdr(
            M(H(T(k, 0), 'base_link'), 12.0, 1.0, 0.0), 'scvt_msgs/msg/MotorState'))
    os.kill(os.getpid(), signal.SIGKILL)
""")


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkill_loses_only_unflushed_and_salvage_restores(tmp_path, storage, capsys):
    bag = tmp_path / 'killed'
    proc = subprocess.run([sys.executable, '-c', _CRASH, str(bag), storage, '3000', '700'],
                          capture_output=True, timeout=120)
    assert proc.returncode == -9, proc.stderr.decode()
    assert not (bag / 'metadata.yaml').exists()
    raw = open_bag(bag)
    assert raw.topics['/motor/state'].count == 3000        # flushed ones, all of them
    assert raw.truncated or storage == 'sqlite3'
    rc = salvage_main([str(bag), '-o', str(tmp_path / 'fixed')])
    out = capsys.readouterr().out
    assert rc == 0 and 'salvaged 3000 messages' in out
    from rosbags.highlevel import AnyReader
    with AnyReader([tmp_path / 'fixed']) as reader:
        secs = [reader.deserialize(r, c.msgtype).header.stamp.sec
                for c, _t, r in reader.messages()]
    assert secs == list(range(3000))
    assert salvage_main([str(bag), '-o', str(tmp_path / 'fixed')]) == 2   # no overwrite


def test_salvage_recovers_part_of_a_cut_chunk(tmp_path, store):
    rec = BagRecorder(tmp_path / 'b', typestore=store)
    h = rec.add_topic('/motor/state', 'scvt_msgs/msg/MotorState')
    M = store.types['scvt_msgs/msg/MotorState']
    H = store.types['std_msgs/msg/Header']
    T = store.types['builtin_interfaces/msg/Time']
    for k in range(2000):
        rec.write(h, k, store.serialize_cdr(M(H(T(k, 0), 'base_link'), 1.0, 1.0, float(k)),
                                            'scvt_msgs/msg/MotorState'))
    rec.flush()
    size_1 = os.path.getsize(tmp_path / 'b' / 'b.mcap')
    for k in range(2000, 4000):
        rec.write(h, k, store.serialize_cdr(M(H(T(k, 0), 'base_link'), 1.0, 1.0, float(k)),
                                            'scvt_msgs/msg/MotorState'))
    rec.flush()
    rec.close()
    (tmp_path / 'cut').mkdir()
    data = (tmp_path / 'b' / 'b.mcap').read_bytes()
    assert data[size_1] == 0x06                      # the second chunk starts here
    chunk_len = int.from_bytes(data[size_1 + 1:size_1 + 9], 'little')
    (tmp_path / 'cut' / 'cut.mcap').write_bytes(data[:size_1 + 9 + int(chunk_len * 0.7)])
    res = salvage(tmp_path / 'cut', tmp_path / 'out')
    assert 2000 <= res.messages < 4000
    assert any('last chunk truncated' in i for i in res.issues)
    speeds = open_bag(tmp_path / 'out')
    assert speeds.topics['/motor/state'].count == res.messages
    shutil.rmtree(tmp_path / 'b')

"""Reading bags as `ros2 bag record` writes them, sqlite3, and bad input."""
import json
import os
import shutil

from mosts_analysis.bag.storage import open_bag
from mosts_analysis.bag.synth import (_stamp, bulk_serialize, STAMP0_NS, SyntheticRun,
                                      write_synthetic_bag)
from mosts_analysis.bag.types import make_typestore
from mosts_analysis.energy_report import main as energy_main, report
import numpy as np
import pytest

QOS_SENSOR = ('- history: keep_last\n  depth: 5\n  reliability: best_effort\n'
              '  durability: volatile\n  deadline:\n    sec: 9223372036\n'
              '    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n'
              '    nsec: 854775807\n  liveliness: automatic\n'
              '  liveliness_lease_duration:\n    sec: 9223372036\n'
              '    nsec: 854775807\n  avoid_ros_namespace_conventions: false')
QOS_OTHER = QOS_SENSOR.replace('best_effort', 'reliable').replace('depth: 5', 'depth: 10')

SERVICE_EVENT_DEF = """service_msgs/ServiceEventInfo info
GetParameters_Request[<=1] request
GetParameters_Response[<=1] response

================================================================================
MSG: service_msgs/ServiceEventInfo
uint8 REQUEST_SENT = 0
uint8 REQUEST_RECEIVED = 1
uint8 RESPONSE_SENT = 2
uint8 RESPONSE_RECEIVED = 3
uint8 event_type
builtin_interfaces/Time stamp
char[16] client_gid
int64 sequence_number

================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec

================================================================================
MSG: rcl_interfaces/GetParameters_Request
string[] names

================================================================================
MSG: rcl_interfaces/GetParameters_Response
ParameterValue[] values
"""


@pytest.fixture(scope='module')
def store():
    return make_typestore()


def _motor_states(store, run, speed=None):
    """(stamps [ns], CDR messages) of the run's motor/state, the speed ``speed`` or 0."""
    t = run.t
    ns = STAMP0_NS + np.round(t * 1e9).astype(np.int64)
    fields = {'header.stamp.sec': ns // 10**9, 'header.stamp.nanosec': ns % 10**9,
              'armature_voltage': run.voltage(t), 'armature_current': run.current(t)}
    if speed is not None:
        fields['speed'] = np.full(t.size, speed)
    M = store.types['scvt_msgs/msg/MotorState']
    return ns, bulk_serialize(store, 'scvt_msgs/msg/MotorState',
                              M(_stamp(store, 0), 0., 0., 0.), t.size, fields)


def write_ros2_record_layout(bagdir, store, run):
    """
    Write a bag in the layout of a Jazzy `ros2 bag record -a`.

    The layout: mcap library writer (CRCs, summary, statistics, zstd chunks); metadata.yaml v9
    with offered_qos_profiles as a YAML string that DISAGREES with the file's channel metadata;
    a service-event channel whose definition rosbags cannot parse.
    """
    from mcap.writer import Writer
    os.makedirs(bagdir)
    fname = 'rosbag2_2026_12_13-08_00_00_0.mcap'
    t = run.t
    ns, motor = _motor_states(store, run, speed=690.0)
    topics = [('/motor/state', 'scvt_msgs/msg/MotorState', motor, ns)]
    ev = [bytes(range(40)) for _ in range(3)]
    topics.append(('/talker/get_parameters/_service_event',
                   'rcl_interfaces/srv/GetParameters_Event', ev, ns[:3]))
    with open(os.path.join(bagdir, fname), 'wb') as fh:
        w = Writer(fh)
        w.start(profile='ros2', library='mcap libmcap 1.4.0')
        chans = []
        for topic, typ, _msgs, _n in topics:
            if typ.endswith('_Event'):
                sid = w.register_schema(typ, 'ros2msg', SERVICE_EVENT_DEF.encode())
                digest = 'RIHS01_' + '1' * 64
            else:
                sid = w.register_schema(typ, 'ros2msg',
                                        store.generate_msgdef(typ, ros_version=2)[0].encode())
                digest = store.hash_rihs01(typ)
            chans.append(w.register_channel(topic, 'cdr', sid, {
                'offered_qos_profiles': QOS_SENSOR, 'topic_type_hash': digest}))
        for k in range(t.size):
            for c, (_topic, _typ, msgs, nn) in zip(chans, topics):
                if k < len(msgs):
                    w.add_message(c, int(nn[k]) + 1000, msgs[k], int(nn[k]), k)
        w.add_metadata('rosbag2', {'serialized_metadata': ''})
        w.finish()
    meta = {'rosbag2_bagfile_information': {
        'version': 9, 'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(ns[-1] - ns[0])},
        'starting_time': {'nanoseconds_since_epoch': int(ns[0])},
        'message_count': t.size + 3,
        'topics_with_message_count': [
            {'topic_metadata': {'name': topic, 'type': typ, 'serialization_format': 'cdr',
                                'offered_qos_profiles': QOS_OTHER,
                                'type_description_hash': 'RIHS01_' + '2' * 64},
             'message_count': len(msgs)} for topic, typ, msgs, _n in topics],
        'compression_format': '', 'compression_mode': '',
        'relative_file_paths': [fname],
        'files': [{'path': fname, 'starting_time': {'nanoseconds_since_epoch': int(ns[0])},
                   'duration': {'nanoseconds': int(ns[-1] - ns[0])},
                   'message_count': t.size + 3}],
        'custom_data': None, 'ros_distro': 'jazzy'}}
    import yaml
    with open(os.path.join(bagdir, 'metadata.yaml'), 'w') as fh:
        yaml.safe_dump(meta, fh, sort_keys=False)


def test_ros2_bag_record_layout_is_accounted(tmp_path, store, capsys):
    run = SyntheticRun(duration=4.0)
    write_ros2_record_layout(tmp_path / 'stock', store, run)
    acc, _r, bag = report(tmp_path / 'stock', baseline=False)
    assert acc['energy'] == pytest.approx(run.energy_exact(), rel=1e-7)
    assert acc['bag']['used']['motor']['decode'] == 'bulk'
    assert '/talker/get_parameters/_service_event' in acc['bag']['skipped']
    assert not [i for i in bag.issues if 'metadata.yaml gives' in i]   # counts agree
    rc = energy_main([str(tmp_path / 'stock'), '--no-baseline'])
    out = capsys.readouterr().out
    assert rc == 0
    assert '_service_event' in out and 'skipped' in out


def test_json_and_figures(tmp_path, store, capsys):
    write_synthetic_bag(tmp_path / 'b', SyntheticRun(duration=3.0, segment_times=(0, 1, 2)),
                        store=store)
    rc = energy_main([str(tmp_path / 'b'), '--json', '--figures', str(tmp_path / 'fig')])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['energy'] > 0 and len(doc['segments']) == 3
    assert doc['paper_table3']['diffdrive_simulation'] == 1389.61
    from mosts_analysis.figures import FIGURES
    pngs = sorted(os.listdir(tmp_path / 'fig'))
    assert pngs == sorted(FIGURES) and len(pngs) == 9
    assert sorted(os.path.basename(f) for f in doc['figures']) == pngs
    for p in pngs:
        with open(tmp_path / 'fig' / p, 'rb') as fh:
            assert fh.read(8) == b'\x89PNG\r\n\x1a\n'


def test_figures_of_a_bag_with_motor_state_only(tmp_path, store, capsys):
    """
    --plots writes every figure also for a bag that holds nothing but motor/state.

    --plots is the older name of --figures; the missing data is said on the figure.
    """
    write_synthetic_bag(tmp_path / 'm', SyntheticRun(duration=2.0), with_scvt=False,
                        with_odom=False, with_mission=False, with_joints=False, store=store)
    rc = energy_main([str(tmp_path / 'm'), '--plots', str(tmp_path / 'fig')])
    out = capsys.readouterr().out
    assert rc == 0, out
    from mosts_analysis.figures import FIGURES
    assert sorted(os.listdir(tmp_path / 'fig')) == sorted(FIGURES)
    assert 'figures: 9 written' in out and 'no mission/state in the bag' in out


def _cli(args, capsys):
    rc = energy_main([str(a) for a in args])
    cap = capsys.readouterr()
    assert 'Traceback' not in cap.err + cap.out
    return rc, cap.err


def test_bad_inputs_give_clear_errors(tmp_path, store, capsys):
    rc, err = _cli([tmp_path / 'nope'], capsys)
    assert rc == 2 and 'no such file' in err
    (tmp_path / 'notabag').mkdir()
    (tmp_path / 'notabag' / 'readme.txt').write_text('hello')
    rc, err = _cli([tmp_path / 'notabag'], capsys)
    assert rc == 2 and 'not a rosbag2 bag' in err
    (tmp_path / 'garbage').mkdir()
    (tmp_path / 'garbage' / 'garbage.mcap').write_bytes(os.urandom(1000))
    rc, err = _cli([tmp_path / 'garbage'], capsys)
    assert rc == 2 and 'not an MCAP file' in err
    (tmp_path / 'zero').mkdir()
    (tmp_path / 'zero' / 'zero.mcap').write_bytes(b'')
    rc, err = _cli([tmp_path / 'zero'], capsys)
    assert rc == 2 and 'empty' in err
    (tmp_path / 'badmeta').mkdir()
    (tmp_path / 'badmeta' / 'metadata.yaml').write_text(': : :\n- [')
    rc, err = _cli([tmp_path / 'badmeta'], capsys)
    assert rc == 2 and 'metadata' in err
    # an empty (closed) bag
    from mosts_analysis.bag.writer import BagRecorder
    rec = BagRecorder(tmp_path / 'empty', typestore=store)
    rec.add_topic('/motor/state', 'scvt_msgs/msg/MotorState')
    rec.close()
    rc, err = _cli([tmp_path / 'empty'], capsys)
    assert rc == 2 and 'no messages' in err
    # a bag without the needed topic names it
    write_synthetic_bag(tmp_path / 'nomotor', SyntheticRun(duration=1.0), store=store)
    shutil.copytree(tmp_path / 'nomotor', tmp_path / 'nomotor2')
    rec = BagRecorder(tmp_path / 'odomonly', typestore=store)
    h = rec.add_topic('/scvt/state', 'scvt_msgs/msg/ScvtState')
    S = store.types['scvt_msgs/msg/ScvtState']
    rec.write(h, 1, store.serialize_cdr(S(_stamp(store, 1), 0., 0., 0., 0., 0., 0., 0., False,
                                          0.), 'scvt_msgs/msg/ScvtState'))
    rec.close()
    rc, err = _cli([tmp_path / 'odomonly'], capsys)
    assert rc == 2 and 'motor/state' in err and '/scvt/state' in err
    rc, err = _cli([tmp_path / 'nomotor', '--max-gap', 'nan'], capsys)
    assert rc == 2 and 'max-gap' in err


def test_truncated_bag_reads_what_is_valid(tmp_path, store, capsys):
    run = SyntheticRun(duration=20.0)
    write_synthetic_bag(tmp_path / 'full', run, store=store)
    full = open_bag(tmp_path / 'full')
    n_full = full.topics['/motor/state'].count
    (tmp_path / 'cut').mkdir()
    src = tmp_path / 'full' / 'full.mcap'
    data = src.read_bytes()
    (tmp_path / 'cut' / 'cut.mcap').write_bytes(data[:int(len(data) * 0.6)])
    bag = open_bag(tmp_path / 'cut')
    assert bag.truncated
    n = bag.topics['/motor/state'].count
    assert 0.3 * n_full < n < n_full
    rc = energy_main([str(tmp_path / 'cut'), '--no-baseline'])
    out = capsys.readouterr().out
    assert rc == 0
    assert 'TRUNCATED' in out and 'without MCAP footer' in out
    # the messages read are exactly the first ones
    arr = open_bag(tmp_path / 'cut').topics['/motor/state'].log_times()
    assert np.array_equal(arr, full.topics['/motor/state'].log_times()[:n])


def test_metadata_count_disagreement_is_reported(tmp_path, store):
    write_synthetic_bag(tmp_path / 'b', SyntheticRun(duration=1.0), store=store)
    meta = (tmp_path / 'b' / 'metadata.yaml').read_text()
    import yaml
    doc = yaml.safe_load(meta)
    for e in doc['rosbag2_bagfile_information']['topics_with_message_count']:
        if e['topic_metadata']['name'] == '/motor/state':
            e['message_count'] += 7
    (tmp_path / 'b' / 'metadata.yaml').write_text(yaml.safe_dump(doc))
    bag = open_bag(tmp_path / 'b')
    assert any('/motor/state' in i and 'metadata.yaml gives' in i for i in bag.issues)


def test_old_sqlite3_layout_without_definitions(tmp_path, store):
    """
    A Humble-style sqlite3 bag gets its types from the built-in Jazzy + scvt_msgs store.

    The bag has no message_definitions table, no type hash column and no metadata.yaml.
    """
    import sqlite3
    run = SyntheticRun(duration=2.0)
    ns, msgs = _motor_states(store, run)
    (tmp_path / 'old').mkdir()
    con = sqlite3.connect(tmp_path / 'old' / 'old_0.db3')
    con.executescript("""
        CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);
        CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL,
                              metadata TEXT NOT NULL);
        CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
                            serialization_format TEXT NOT NULL,
                            offered_qos_profiles TEXT NOT NULL);
        CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
                              timestamp INTEGER NOT NULL, data BLOB NOT NULL);
        INSERT INTO schema VALUES (3, 'humble');""")
    con.execute('INSERT INTO topics VALUES (1, ?, ?, ?, ?)',
                ('/motor/state', 'scvt_msgs/msg/MotorState', 'cdr', QOS_SENSOR))
    con.executemany('INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)',
                    [(int(a), b) for a, b in zip(ns, msgs)])
    con.commit()
    con.close()
    acc, _r, bag = report(tmp_path / 'old', baseline=False)
    assert bag.storage == 'sqlite3'
    assert acc['energy'] == pytest.approx(run.energy_exact(), rel=1e-7)
    assert any('no metadata.yaml' in i for i in bag.issues)


def test_progress_bar_only_when_enabled(capsys):
    from mosts_analysis.energy_report import Progress
    p = Progress(100, enabled=True)
    p(50)
    p(50)
    p.close()
    assert '100.0%' in capsys.readouterr().err
    q = Progress(100, enabled=False)
    q(100)
    q.close()
    assert capsys.readouterr().err == ''

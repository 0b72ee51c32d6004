"""Mission file format: loading, validation and round trip (pure Python)."""
import math
import os

import pytest

from scvt_core.planning.mission import (default_missions_dir, EntryType, load_mission, Mission,
                                        mission_to_yaml, MissionError, one_pivot_mission,
                                        PivotSegment, StraightSegment, WaitSegment)

MISSIONS = default_missions_dir()
PAPER = os.path.join(MISSIONS, 'paper.yaml')

GOOD = """
name: t
segments:
  - {type: straight, distance: 2.0, time: 3.0}
  - {type: pivot, angle_deg: 45, direction: cw, max_speed: 0.5}
  - {type: wait, time: 1.0}
"""


def test_paper_mission_loads():
    m = load_mission(PAPER)
    assert isinstance(m, Mission) and m.name == 'paper'
    assert m.duration == 22.0
    kinds = [s.type for s in m.segments]
    assert kinds == ['straight', 'pivot', 'straight', 'pivot', 'straight']
    assert sum(s.distance for s in m.segments if s.type == 'straight') == pytest.approx(20.0)
    pivots = [s for s in m.segments if isinstance(s, PivotSegment)]
    assert pivots[0].angle == pytest.approx(math.pi / 2) and pivots[0].direction == 'ccw'
    assert pivots[1].angle == pytest.approx(-math.pi / 2) and pivots[1].direction == 'cw'


def test_every_shipped_mission_loads():
    files = [f for f in os.listdir(MISSIONS) if f.endswith('.yaml')]
    assert 'paper.yaml' in files and 'example.yaml' in files
    for f in files:
        load_mission(os.path.join(MISSIONS, f))


def test_text_and_types():
    m = load_mission(GOOD)
    a, b, c = m.segments
    assert isinstance(a, StraightSegment) and a.time == 3.0 and a.label == 'straight 1'
    assert isinstance(b, PivotSegment) and b.angle == pytest.approx(-math.pi / 4)
    assert isinstance(c, WaitSegment)
    assert [s.type for s in m.segments] == [EntryType.STRAIGHT, EntryType.PIVOT, EntryType.WAIT]


def test_round_trip():
    m = load_mission(PAPER)
    m2 = load_mission(mission_to_yaml(m))
    assert m2.segments == m.segments and m2.duration == m.duration and m2.name == m.name


def test_one_pivot_mission():
    m = load_mission(one_pivot_mission(-1.0))
    assert len(m.segments) == 1 and m.segments[0].angle == pytest.approx(-1.0)
    with pytest.raises(MissionError):
        one_pivot_mission(float('nan'))
    with pytest.raises(MissionError):
        one_pivot_mission(0.0)


@pytest.mark.parametrize('text, entry, words', [
    ('name: t\nsegments:\n  - {type: straight, distance: 1, time: -2}\n',
     'segments[0]', "'time' must be > 0"),
    ('name: t\nsegments:\n  - {type: straight, distance: 0, time: 2}\n',
     'segments[0]', "'distance' must be > 0"),
    ('name: t\nsegments:\n  - {type: straight, distance: .nan, time: 2}\n',
     'segments[0]', 'finite'),
    ('name: t\nsegments:\n  - {type: straight, distance: 1, time: .inf}\n',
     'segments[0]', 'finite'),
    ('name: t\nsegments:\n  - {type: straight, distance: 1, time: 2, speed: 3}\n',
     "segments[0] (straight 'straight 1')", 'unknown key(s) speed'),
    ('name: t\nsegments:\n  - {type: jump, distance: 1}\n', 'segments[0]', "'type'"),
    ('name: t\nsegments:\n  - {type: [straight], distance: 1}\n', 'segments[0]', "'type'"),
    ('name: t\nsegments:\n  - {type: straight, distance: 1}\n', 'segments[0]', "'time'"),
    ('name: t\nsegments:\n  - {type: straight, time: 1}\n', 'segments[0]',
     "'distance' is required"),
    ('name: t\nsegments:\n  - {type: straight, distance: 1, time: 2, ramp_time: 1.5}\n',
     'segments[0]', 'more than half'),
    ('name: t\nsegments:\n  - {type: pivot, angle_deg: 90, direction: left, time: 1}\n',
     'segments[0]', "'direction'"),
    ('name: t\nsegments:\n  - {type: pivot, angle_deg: 90, angle: 1.0, direction: cw, time: 1}\n',
     'segments[0]', 'exactly one'),
    ('name: t\nsegments:\n  - {type: pivot, angle_deg: 400, direction: cw, time: 1}\n',
     'segments[0]', '360'),
    ('name: t\nsegments:\n  - {type: pivot, angle_deg: "90", direction: cw, time: 1}\n',
     'segments[0]', 'must be a number'),
    ('name: t\nsegments:\n  - {type: wait, time: 0}\n', 'segments[0]', "'time' must be > 0"),
    ('name: t\nsegments:\n  - {type: straight, distance: 1, time: 2, reverse: 1}\n',
     'segments[0]', "'reverse'"),
    ('name: t\nsegments: []\n', 'mission', 'non-empty'),
    ('segments:\n  - {type: wait, time: 1}\n', 'mission', "'name'"),
    ('name: t\nspeed: 3\nsegments:\n  - {type: wait, time: 1}\n', 'mission', 'unknown key'),
    ('name: t\nduration: -1\nsegments:\n  - {type: wait, time: 1}\n', 'mission', "'duration'"),
    ('name: t\nlimits: {max_speed: -1}\nsegments:\n  - {type: wait, time: 1}\n', 'limits',
     'max_speed'),
    ('name: t\nlimits: {top_speed: 1}\nsegments:\n  - {type: wait, time: 1}\n', 'limits',
     'unknown key'),
    ('name: t\nsegments:\n  - 3\n', 'segments[0]', 'mapping'),
    ('- 1\n- 2\n', '<text>', 'mapping at the top level'),
])
def test_invalid_missions_name_entry_and_reason(text, entry, words):
    with pytest.raises(MissionError) as exc:
        load_mission(text)
    msg = str(exc.value)
    assert msg.startswith(entry), msg
    assert words in msg, msg


def test_file_errors(tmp_path):
    with pytest.raises(MissionError, match='not found'):
        load_mission(str(tmp_path / 'nope.yaml'))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: [unclosed\n')
    with pytest.raises(MissionError, match='not valid YAML'):
        load_mission(str(bad))
    binary = tmp_path / 'bin.yaml'
    binary.write_bytes(b'\xff\xfe\x00garbage')
    with pytest.raises(MissionError):
        load_mission(str(binary))
    with pytest.raises(MissionError, match='empty'):
        load_mission('')

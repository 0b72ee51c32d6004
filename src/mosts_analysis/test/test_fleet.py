"""
Many bags at once (mosts_analysis.fleet, energy_fleet / energy_report fleet).

One row per mission, a corrupt or truncated bag a row with its reason while the others
finish, the same rows from a local process pool, in-process and on a Dask cluster.
"""
import csv
import math
import os

from mosts_analysis import fleet
from mosts_analysis.bag_from_batch import record_mission, write_recording
from mosts_analysis.energy_report import main as energy_report_main
from mosts_analysis.energy_report import report
import pytest
from scvt_core.params import load_parameters
from scvt_core.plant import PlantOptions

MISSION = """name: hop
segments:
  - type: straight
    label: run
    distance: 3.0
    time: 3.0
  - type: pivot
    label: turn
    angle_deg: 90
    direction: cw
    time: 1.0
    switch_time: 0.6
  - type: straight
    label: back
    distance: 1.0
    time: 1.5
"""


@pytest.fixture(scope='module')
def tree(tmp_path_factory):
    root = tmp_path_factory.mktemp('fleet')
    params = load_parameters()
    rec = record_mission(MISSION, params, PlantOptions(losses=True))
    write_recording(root / 'a' / 'run1', rec)
    write_recording(root / 'a' / 'run2', rec, storage='sqlite3')
    write_recording(root / 'b' / 'nomotor', rec, topics={'/scvt/state', '/mission/state'})
    full = tmp_path_factory.mktemp('full') / 'bag'
    write_recording(full, rec)
    src = next(full.glob('*.mcap'))
    (root / 'b' / 'cut').mkdir(parents=True)
    data = src.read_bytes()
    (root / 'b' / 'cut' / 'cut.mcap').write_bytes(data[:len(data) // 2])
    (root / 'c').mkdir()
    (root / 'c' / 'garbage.mcap').write_bytes(b'not a bag at all' * 100)
    (root / 'empty' / 'deeper').mkdir(parents=True)
    return root, params, rec


def _same(a, b):
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert ra.keys() == rb.keys()
        for k in ra:
            x, y = ra[k], rb[k]
            if isinstance(x, float) and math.isnan(x):
                assert isinstance(y, float) and math.isnan(y), k
            else:
                assert x == y, (k, x, y)


def test_find_bags_walks_the_trees(tree):
    root, _p, _r = tree
    bags, missing = fleet.find_bags([root, root / 'nowhere'])
    rel = [os.path.relpath(b, root) for b in bags]
    assert rel == ['a/run1', 'a/run2', 'b/cut', 'b/nomotor', 'c']
    assert missing == [str(root / 'nowhere')]


def test_corrupt_and_truncated_bags_are_rows_and_the_others_finish(tree):
    root, params, rec = tree
    res = fleet.run_fleet([root], params, jobs=2)
    by = {os.path.relpath(r['bag'], root): r for r in res.rows}
    assert set(by) == {'a/run1', 'a/run2', 'b/cut', 'b/nomotor', 'c'}
    for good in ('a/run1', 'a/run2'):
        r = by[good]
        acc = report(root / good, params)[0]
        m = acc['missions'][0]
        assert r['status'] == 'ok' and r['end'] == 'done' and r['name'] == 'hop'
        assert r['energy'] == m['energy']
        assert r['energy_at_start_speed'] == m['energy_at_start_speed']
        assert r['energy_per_metre'] == m['energy_per_metre']
        assert r['ratio'] == m['ratio_to_baseline'] and r['ratio'] > 0
        assert r['peak_current'] == m['peak_current']
        assert r['energy'] == pytest.approx(rec.result.energy, rel=0.01)
    assert by['a/run1']['energy'] == pytest.approx(by['a/run2']['energy'], rel=1e-12)
    assert by['c']['status'] == 'error' and 'MCAP' in by['c']['reason']
    assert by['b/nomotor']['status'] == 'error' and 'motor/state' in by['b/nomotor']['reason']
    cut = by['b/cut']
    assert cut['status'] == 'truncated' and 'footer' in cut['reason']
    assert cut['end'] == 'open' and cut['energy'] < by['a/run1']['energy']
    s = res.summary
    assert s['errors'] == 2 and s['done'] == 2 and s['not_done'] == 1
    assert s['energy']['median'] == pytest.approx(by['a/run1']['energy'], rel=1e-9)


def test_the_same_rows_in_process_in_a_pool_and_on_dask(tree):
    distributed = pytest.importorskip('distributed')
    root, params, _rec = tree
    local = fleet.run_fleet([root], params, jobs=2).rows
    _same(local, fleet.run_fleet([root], params, jobs=1).rows)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        on_dask = fleet.run_fleet([root], params, scheduler=cluster.scheduler_address).rows
    _same(local, on_dask)


def test_the_tables_and_the_figure(tree, tmp_path, capsys):
    root, _p, _r = tree
    prefix = tmp_path / 'out' / 'fleet'
    assert energy_report_main(['fleet', str(root / 'a'), str(root / 'c'), '--out', str(prefix),
                               '--jobs', '2']) == 1            # a row with an error
    out = capsys.readouterr().out
    assert '3 bags, 2 missions, 1 errors' in out
    rows = list(csv.DictReader(open(f'{prefix}.csv')))
    assert [r['status'] for r in rows] == ['ok', 'ok', 'error']
    assert tuple(rows[0]) == fleet.FIELDS
    assert float(rows[0]['energy']) > 0 and float(rows[0]['ratio']) > 0
    md = open(f'{prefix}.md').read()
    assert '## Table 3 across the runs' in md and '| MOSTS / differential drive | 2 |' in md
    assert '727.86' in md and '1389.61' in md
    assert (tmp_path / 'out' / 'fleet.png').stat().st_size > 10_000
    assert fleet.main([str(root / 'a'), '--out', str(tmp_path / 'ok'), '--no-figure']) == 0
    assert fleet.main([str(root / 'empty'), '--out', str(tmp_path / 'none')]) == 2
    assert 'no bag found' in capsys.readouterr().err

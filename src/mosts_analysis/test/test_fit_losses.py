"""
Loss identification from a bag (mosts_analysis.fit, fit_losses / energy_report --fit).

The bags come from the sim plant with its losses on: five parameter sets, each loss
parameter perturbed by up to +-30 % from config/mosts.yaml (the bearing friction, 0 by
default, around 0.02 Nm), run through the batch mode and written at the contract's rates
with 20 mA of current-sensor noise. The fit starts from the file's values and must get
every parameter it calls identifiable within 10 %, say why for the others, and give
parameters with which the batch re-simulation draws the bag's energy within 3 %.
"""
import json
import shutil
from types import SimpleNamespace

from mosts_analysis import fit as F
from mosts_analysis.bag.synth import SyntheticRun, write_synthetic_bag
from mosts_analysis.bag_from_batch import bag_from_batch, write_recording
from mosts_analysis.energy_report import main as energy_report_main
from mosts_analysis.energy_report import report
from mosts_analysis.fit_cli import main as fit_main
from mosts_analysis.fit_cli import write_params_file
from mosts_sim.batch import run_mission
import numpy as np
import pytest
from scvt_core.params import default_config_path, load_parameters, ParameterError
from scvt_core.plant import PlantOptions

NOISE = 0.02                    # current-sensor noise [A]
FRICTION_NOMINAL = 0.02         # [Nm]: motor.friction_torque is 0 in the file
SETS = 5


def _truth(given, f):
    sp, mp = given.scvt, given.motor
    return given.replace(
        scvt={'spin_mu_static': sp.spin_mu_static * f[0], 'mu_kinetic': sp.mu_kinetic * f[1],
              'stribeck_velocity': sp.stribeck_velocity * f[2]},
        motor={'friction_torque': FRICTION_NOMINAL * f[3],
               'armature_resistance': mp.armature_resistance * f[4]})


@pytest.fixture(scope='module')
def given_file(tmp_path_factory):
    """config/mosts.yaml as it is now (others may edit it while the tests run)."""
    path = tmp_path_factory.mktemp('given') / 'mosts.yaml'
    shutil.copy(default_config_path(), path)
    return str(path)


@pytest.fixture(scope='module')
def sets(tmp_path_factory, given_file):
    given = load_parameters(given_file)
    rng = np.random.default_rng(20021105)
    tmp = tmp_path_factory.mktemp('fitbags')
    out = []
    for k in range(SETS):
        while True:
            try:
                truth = _truth(given, rng.uniform(0.7, 1.3, 5))
                break
            except ParameterError:
                continue
        path = tmp / f'set{k}'
        rec = bag_from_batch(path, None, truth,
                             PlantOptions(losses=True, current_noise=NOISE, seed=k))
        out.append(SimpleNamespace(k=k, truth=truth, path=path, rec=rec,
                                   fit=F.fit_bag(path, given)))
    return SimpleNamespace(given=given, file=given_file, runs=out)


def test_identifiable_parameters_within_10_percent(sets):
    table = []
    for s in sets.runs:
        res = s.fit
        assert set(res.parameters) == set(F.DEFAULT_FREE)
        for p in res.parameters.values():
            true = F._get(s.truth, p.name)
            err = (p.value - true) / true
            table.append(f'set {s.k} {p.name:28} true {true:.5g} fit {p.value:.5g} '
                         f'{100 * err:+6.2f} % {"identified" if p.identifiable else "not"}')
            if p.identifiable:
                assert abs(err) <= 0.10, table[-1]
                assert p.reason == ''
            else:
                assert p.reason, p.name
        # the copper resistance shows in every run's electrical balance
        assert res.parameters[F.R_A].identifiable, table
        assert res.samples > 0.9 * s.rec.fast['stamp'].size
    print('\n'.join(table))


def test_the_estimate_explains_the_current_and_the_given_values_do_not(sets):
    """
    The estimate leaves a residual at the sensor noise; the file's values do not.

    The estimate: identified parameters at their values, the others moved only along the
    combinations the run pins down. The file's values are those from which each set is
    perturbed.
    """
    from mosts_analysis import fit_model as fm
    for s in sets.runs:
        d, _run, _bag = F.load_fit_data(s.path, sets.given)
        mech = next(b for b in s.fit.blocks if b.name == 'mechanical')
        assert mech.rms <= NOISE
        r_given = fm.mechanical_current(d, sets.given) - d.current[d.mech]
        assert float(np.sqrt(np.mean(r_given ** 2))) > 5 * NOISE
        r_fit = fm.mechanical_current(d, s.fit.params) - d.current[d.mech]
        assert float(np.sqrt(np.mean(r_fit ** 2))) == pytest.approx(mech.rms, rel=1e-6)


def test_resimulation_with_the_written_file_draws_the_bags_energy(sets, tmp_path):
    lines = []
    for s in sets.runs:
        out = write_params_file(tmp_path / f'fit{s.k}.yaml', s.fit, sets.file, str(s.path))
        text = open(out).read()
        assert text.lstrip().startswith('#') and '/**:' in text and 'ros__parameters:' in text
        fitted = load_parameters(out)
        for p in s.fit.parameters.values():
            assert F._get(fitted, p.name) == pytest.approx(p.value, rel=1e-5)
        # what the fit does not touch is as given
        assert fitted.vehicle == sets.given.vehicle and fitted.pivot == sets.given.pivot
        assert fitted.motor.torque_constant == sets.given.motor.torque_constant
        e_bag = report(s.path, sets.given, baseline=False)[0]['mission_energy']
        e_sim = run_mission(params=fitted, losses=True).energy
        lines.append(f'set {s.k}: bag {e_bag:.2f} J, re-simulated {e_sim:.2f} J '
                     f'({100 * (e_sim / e_bag - 1):+.2f} %)')
        assert e_sim == pytest.approx(e_bag, rel=0.03), lines[-1]
    print('\n'.join(lines))


def test_a_run_that_never_moves_says_what_it_cannot_tell(tmp_path):
    mission = 'name: still\nsegments:\n  - type: wait\n    time: 6.0\n'
    bag_from_batch(tmp_path / 'still', mission, load_parameters(),
                   PlantOptions(losses=True, current_noise=NOISE, seed=7))
    res = F.fit_bag(tmp_path / 'still', load_parameters(), F.DEFAULT_FREE + (F.LOAD,))
    p = res.parameters
    assert not p[F.LOAD].identifiable and 'wheels never turned' in p[F.LOAD].reason
    assert p[F.LOAD].value == load_parameters().vehicle.load_torque
    for name in (F.MU_S, F.V_STR):
        assert not p[name].identifiable
        assert 'variator angle never left 0' in p[name].reason
    assert not p[F.FRICTION].identifiable and not p[F.MU_K].identifiable
    assert p[F.R_A].identifiable
    assert res.theta_range == (0.0, 0.0)


# ------------------------------------------------------------------ bad input
def _expect_reason(capsys, argv, *words):
    assert fit_main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith('fit_losses: ') and 'Traceback' not in err
    for w in words:
        assert w in err, err
    return err


def test_bad_bags_get_a_reason(sets, tmp_path, capsys):
    rec = sets.runs[0].rec
    write_recording(tmp_path / 'no_motor', rec, topics={'/scvt/state', '/joint_states',
                                                        '/mission/state'})
    _expect_reason(capsys, [str(tmp_path / 'no_motor')], 'motor/state')
    write_recording(tmp_path / 'no_scvt', rec, topics={'/motor/state', '/joint_states'})
    _expect_reason(capsys, [str(tmp_path / 'no_scvt')], 'scvt/state')
    write_synthetic_bag(tmp_path / 'short', SyntheticRun(duration=1.0, rate=250.0))
    _expect_reason(capsys, [str(tmp_path / 'short')], 'at least')
    (tmp_path / 'garbage').mkdir()
    (tmp_path / 'garbage' / 'x.mcap').write_bytes(b'\x89MCAP0\r\n' + bytes(range(256)) * 40)
    _expect_reason(capsys, [str(tmp_path / 'garbage')])
    _expect_reason(capsys, [str(tmp_path / 'nowhere')], 'no such file')


def test_non_finite_and_truncated_bags(sets, tmp_path, capsys):
    import dataclasses
    rec = sets.runs[0].rec
    fast = {k: v.copy() for k, v in rec.fast.items()}
    fast['armature_current'][::7] = np.nan
    fast['input_speed'][5::11] = np.inf
    write_recording(tmp_path / 'nan', dataclasses.replace(rec, fast=fast))
    res = F.fit_bag(tmp_path / 'nan', sets.given)
    assert any('not finite' in n for n in res.notes)
    assert res.parameters[F.R_A].identifiable
    fast['armature_current'][:] = np.nan
    write_recording(tmp_path / 'allnan', dataclasses.replace(rec, fast=fast))
    _expect_reason(capsys, [str(tmp_path / 'allnan')], 'usable samples')
    # a recording cut off (no footer, no metadata): what is valid, with the bag's issue
    src = next(sets.runs[0].path.glob('*.mcap'))
    (tmp_path / 'cut').mkdir()
    data = src.read_bytes()
    (tmp_path / 'cut' / 'cut.mcap').write_bytes(data[:int(0.6 * len(data))])
    res = F.fit_bag(tmp_path / 'cut', sets.given)
    assert any('footer' in n for n in res.notes)
    assert res.duration < 0.8 * sets.runs[0].fit.duration
    (tmp_path / 'stub').mkdir()
    (tmp_path / 'stub' / 'stub.mcap').write_bytes(data[:2000])
    _expect_reason(capsys, [str(tmp_path / 'stub')])


def test_energy_report_fit_writes_the_file_and_json(sets, tmp_path, capsys):
    s = sets.runs[0]
    out, js = tmp_path / 'fitted.yaml', tmp_path / 'fit.json'
    rc = energy_report_main(['--fit', str(s.path), '--params', sets.file, '--out', str(out),
                             '--json', str(js)])
    assert rc == 0
    text = capsys.readouterr().out
    assert 'identified' in text and f'written: {out}' in text
    d = json.loads(js.read_text())
    assert F.R_A in d['identified'] and d['written'] == str(out)
    assert set(d['identified']) | set(d['unidentified']) == set(F.DEFAULT_FREE)
    assert load_parameters(str(out)).motor.armature_resistance == pytest.approx(
        d['parameters'][F.R_A]['value'], rel=1e-5)

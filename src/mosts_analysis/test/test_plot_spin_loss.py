"""plot_spin_loss: the paper's Fig. 8 analogue from scvt_core.spin_loss."""
from mosts_analysis.plots.spin_loss import main, PAPER_BAND, spin_loss_figure
import pytest
from scvt_core.params import load_parameters


def test_figure_and_totals(tmp_path, capsys):
    png = tmp_path / 'sub' / 'fig8.png'
    assert main([str(png), '--points', '13']) == 0
    out = capsys.readouterr().out
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20000
    assert 'total max' in out and f'wrote {png}' in out


def test_sweep_at_3000_rpm_is_the_papers_band(tmp_path):
    """
    The spin moment sweep at 3000 rpm lies in the band of the paper's Fig. 8.

    With the calibrated spin law the total over 0..60 deg has Fig. 8's maximum ("almost 0.076
    Nm") and average (0.072 Nm) within 2 %, and each curve is the per-contact moment counted
    twice.
    """
    p = load_parameters().scvt
    _path, res = spin_loss_figure(p, str(tmp_path / 'fig8.png'), points=31)
    mean, peak = PAPER_BAND
    assert res['total_mean'] == pytest.approx(mean, rel=0.02)
    assert res['total_max'] == pytest.approx(peak, rel=0.02)
    r = res['rows'][10]
    assert r['total'] == pytest.approx(2 * (r['input_disc'] + r['output_disc'] + r['variator']))


@pytest.mark.parametrize('args', [['--points', '1'], ['--input-speed-rpm', '-5'],
                                  ['--theta-max-deg', '95'], ['--mu-kinetic', '-1']])
def test_bad_arguments_give_a_reason(tmp_path, capsys, args):
    assert main([str(tmp_path / 'x.png'), *args]) == 2
    assert 'plot_spin_loss:' in capsys.readouterr().err
    assert not (tmp_path / 'x.png').exists()

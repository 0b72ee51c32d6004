"""The exit codes and error lines every mosts_analysis command shares."""
from mosts_analysis import cli
import pytest


def test_a_value_is_returned_with_code_0():
    assert cli.guarded('prog', (ValueError,), lambda: 42) == (0, 42)


def test_an_expected_error_is_one_line_and_code_2(capsys):
    def bad():
        raise ValueError('no such bag')
    assert cli.guarded('prog', (ValueError,), bad) == (cli.USER_ERROR, None)
    assert capsys.readouterr().err == 'prog: no such bag\n'


def test_an_unexpected_error_is_an_internal_error_without_traceback(capsys):
    def bad():
        raise ZeroDivisionError('boom')
    assert cli.guarded('prog', (ValueError,), bad) == (cli.INTERNAL_ERROR, None)
    err = capsys.readouterr().err
    assert err == 'prog: internal error: ZeroDivisionError: boom\n'


def test_ctrl_c_is_130():
    def interrupted():
        raise KeyboardInterrupt
    assert cli.guarded('prog', (ValueError,), interrupted) == (cli.INTERRUPTED, None)


def test_output_that_cannot_be_written_is_code_2(tmp_path, capsys):
    dest = tmp_path / 'missing' / 'out.json'
    assert cli.write_output('prog', lambda: cli.write_json('{}', str(dest))) == cli.USER_ERROR
    assert capsys.readouterr().err.startswith('prog: cannot write output: ')


@pytest.mark.parametrize('dest', ['-', 'file'])
def test_json_goes_to_stdout_or_to_the_file(tmp_path, capsys, dest):
    path = '-' if dest == '-' else str(tmp_path / 'out.json')
    assert cli.write_output('prog', lambda: cli.write_json('{"a": 1}', path)) == 0
    out = capsys.readouterr().out
    if dest == '-':
        assert out == '{"a": 1}\n'
    else:
        assert out == '' and (tmp_path / 'out.json').read_text() == '{"a": 1}\n'

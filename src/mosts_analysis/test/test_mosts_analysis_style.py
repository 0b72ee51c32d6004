"""mosts_analysis's code style, checked as ament_python packages check theirs."""
import os

from ament_flake8.main import main_with_errors
from ament_pep257.main import main as pep257_main

PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_flake8():
    rc, errors = main_with_errors(argv=[PACKAGE])
    assert rc == 0, f'{len(errors)} code style errors / warnings:\n' + '\n'.join(errors)


def test_pep257():
    assert pep257_main(argv=[PACKAGE]) == 0, 'docstring style errors (printed above)'

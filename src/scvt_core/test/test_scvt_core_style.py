"""scvt_core's code style, checked as ament_python packages check theirs."""
from mosts_testing import style


def test_flake8():
    style.assert_flake8(__file__)


def test_pep257():
    style.assert_pep257(__file__)

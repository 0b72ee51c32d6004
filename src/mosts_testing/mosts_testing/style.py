"""
The ament code-style checks of a package, for its test/test_<package>_style.py.

ament_flake8 and ament_pep257 with the ROS 2 default configuration, over the whole
package (code, tests, benchmarks, setup.py), as ament_python packages run them.
"""
import os

from ament_flake8.main import main_with_errors
from ament_pep257.main import main as pep257_main


def package_of(test_file: str) -> str:
    """Return the package folder of a file in its test/ folder."""
    return os.path.dirname(os.path.dirname(os.path.abspath(test_file)))


def assert_flake8(test_file: str) -> None:
    """Fail with every finding when ament_flake8 finds any in the test file's package."""
    rc, errors = main_with_errors(argv=[package_of(test_file)])
    assert rc == 0, f'{len(errors)} code style errors / warnings:\n' + '\n'.join(errors)


def assert_pep257(test_file: str) -> None:
    """Fail when ament_pep257 finds a docstring error in the test file's package."""
    assert pep257_main(argv=[package_of(test_file)]) == 0, \
        'docstring style errors (printed above)'

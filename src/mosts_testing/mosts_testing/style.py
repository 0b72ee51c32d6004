"""
The ament code-style checks of a package, for its test/test_<package>_style.py.

ament_flake8 and ament_pep257 with the ROS 2 default configuration, over the whole
package (code, tests, benchmarks, setup.py), as ament_python packages run them. Each
runs in a process of its own, in the package's folder: flake8 forks its workers, and a
fork of a test process that holds rclpy's threads can deadlock.
"""
import os
import subprocess
import sys


def package_of(test_file: str) -> str:
    """Return the package folder of a file in its test/ folder."""
    return os.path.dirname(os.path.dirname(os.path.abspath(test_file)))


def _lint(tool: str, test_file: str) -> None:
    pkg = package_of(test_file)
    proc = subprocess.run([sys.executable, '-m', f'{tool}.main', pkg], cwd=pkg,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f'{tool} found errors in {pkg}:\n{proc.stdout}{proc.stderr}'


def assert_flake8(test_file: str) -> None:
    """Fail with every finding when ament_flake8 finds any in the test file's package."""
    _lint('ament_flake8', test_file)


def assert_pep257(test_file: str) -> None:
    """Fail with every finding when ament_pep257 finds any in the test file's package."""
    _lint('ament_pep257', test_file)

"""
ament_python package mosts_bringup: metadata and entry points in setup.cfg.

The data files are listed here: the node configuration of the workspace's config/ (all but
mosts.yaml, which scvt_core installs) and the launch file install with this package, and
setup.cfg cannot name files outside the package folder.
"""
from glob import glob
import os

from setuptools import setup

package_name = 'mosts_bringup'
_config = os.path.relpath(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                       '..', '..', 'config'))


def _files(*pattern):
    return sorted(f for f in glob(os.path.join(_config, *pattern)) if os.path.isfile(f))


setup(data_files=[
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
    ('share/' + package_name + '/config',
     [f for f in _files('*.yaml') if not f.endswith('mosts.yaml')] + _files('*.xml')),
    ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))),
])

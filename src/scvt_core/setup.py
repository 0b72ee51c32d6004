"""
ament_python package scvt_core: metadata and entry points in setup.cfg.

The data files are listed here: the workspace's config/mosts.yaml and missions install
with this package, and setup.cfg cannot name files outside the package folder.
"""
from glob import glob
import os

from setuptools import setup

package_name = 'scvt_core'
_config = os.path.relpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..',
                                       'config'))


def _files(*pattern):
    return sorted(f for f in glob(os.path.join(_config, *pattern)) if os.path.isfile(f))


setup(data_files=[
    ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
    ('share/' + package_name, ['package.xml']),
    ('share/' + package_name + '/config', _files('mosts.yaml')),
    ('share/' + package_name + '/config/missions', _files('missions', '*.yaml')),
])

"""
ament_python package mosts_bringup.

Bringup of the MOSTS graph: the launch file, the node configuration, the graph
description and the launcher that make demo uses.
"""
from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'mosts_bringup'
_config = os.path.relpath(os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                       '..', '..', 'config'))


def _files(*pattern):
    return sorted(f for f in glob(os.path.join(_config, *pattern)) if os.path.isfile(f))


setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config',
         [f for f in _files('*.yaml') if not f.endswith('mosts.yaml')] + _files('*.xml')),
        ('share/' + package_name + '/launch', sorted(glob('launch/*.launch.py'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='MOSTS developers',
    maintainer_email='mosts-dev@example.com',
    description=('Bringup of the MOSTS graph: the launch file, the node configuration, '
                 'the graph description and the launcher that make demo uses.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'robot_description = mosts_bringup.description:main',
            'demo = mosts_bringup.demo:main',
        ],
    },
)

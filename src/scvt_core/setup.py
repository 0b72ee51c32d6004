"""
ament_python package scvt_core.

The rclpy-free core of MOSTS: S-CVT physics, plant model, control law, planning,
sequencing, energy integration and the graph contract.
"""
from glob import glob
import os

from setuptools import find_packages, setup

package_name = 'scvt_core'
_config = os.path.relpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', '..',
                                       'config'))


def _files(*pattern):
    return sorted(f for f in glob(os.path.join(_config, *pattern)) if os.path.isfile(f))


setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', _files('mosts.yaml')),
        ('share/' + package_name + '/config/missions', _files('missions', '*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='MOSTS developers',
    maintainer_email='mosts-dev@example.com',
    description=('The rclpy-free core of MOSTS: S-CVT physics, plant model, control law, '
                 'planning, sequencing, energy integration and the graph contract.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'spin_loss = scvt_core.spin_loss:main',
        ],
    },
)

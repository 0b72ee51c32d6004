"""ament_python package: the simulated MOSTS plant, its batch mode and the MCU emulator."""
import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'mosts_sim'
_here = os.path.dirname(os.path.abspath(__file__))
_config = os.path.relpath(os.path.join(_here, '..', '..', 'config'), _here)


def _files(pattern):
    return sorted(f for f in glob(pattern) if os.path.isfile(f))


setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', _files(os.path.join(_config, '*.yaml'))
         + _files(os.path.join(_config, '*.xml'))),
        ('share/' + package_name + '/config/missions',
         _files(os.path.join(_config, 'missions', '*.yaml'))),
        ('share/' + package_name + '/launch', _files('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='MOSTS developers',
    maintainer_email='mosts-dev@example.com',
    description='Simulated MOSTS plant (same interface as mosts_driver), batch mission runner '
                'and MCU emulator for hardware-in-the-loop tests.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'plant = mosts_sim.nodes.plant:main',
            'batch_mission = mosts_sim.batch:main',
            'mcu_emulator = mosts_sim.mcu_emulator:main',
        ],
    },
)

"""
ament_python package mosts_sim: the simulated MOSTS hardware.

The plant node (same interface as mosts_driver), the batch mission runner and the MCU emulator
for hardware-in-the-loop runs.
"""
from setuptools import find_packages, setup

package_name = 'mosts_sim'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='MOSTS developers',
    maintainer_email='mosts-dev@example.com',
    description='The simulated MOSTS hardware: the plant node (same interface as mosts_driver), '
                'the batch mission runner and the MCU emulator for hardware-in-the-loop runs.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'plant = mosts_sim.nodes.plant:main',
            'batch_mission = mosts_sim.batch:main',
            'mcu_emulator = mosts_sim.mcu.cli:main',
        ],
    },
)

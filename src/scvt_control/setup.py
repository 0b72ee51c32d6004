"""ament_python package: the S-CVT model library and the deciding nodes of MOSTS."""
import os
from glob import glob

from setuptools import find_packages, setup

package_name = 'scvt_control'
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
    description='S-CVT model, shift controller, variator planner, pivot sequencer, '
                'recorder and offline analysis for MOSTS.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'shift_controller = scvt_control.nodes.shift_controller:main',
            'variator_planner = scvt_control.nodes.variator_planner:main',
            'pivot_sequencer = scvt_control.nodes.pivot_sequencer:main',
            'recorder = scvt_control.nodes.recorder:main',
            'energy_report = scvt_control.bag.energy_report:main',
            'bag_salvage = scvt_control.bag.salvage:main',
            'spin_loss = scvt_control.spin_loss:main',
            'plot_shift_tracking = scvt_control.plots.shift_tracking:main',
            'plot_plan = scvt_control.plots.plan:main',
        ],
    },
)

"""
ament_python package scvt_control.

The deciding nodes of MOSTS: the feedback-linearizing shift controller, the variator planner
and the pivot-switch sequencer.
"""
from setuptools import find_packages, setup

package_name = 'scvt_control'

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
    description='The deciding nodes of MOSTS: the feedback-linearizing shift controller, the '
                'variator planner and the pivot-switch sequencer.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'shift_controller = scvt_control.nodes.shift_controller:main',
            'variator_planner = scvt_control.nodes.variator_planner:main',
            'pivot_sequencer = scvt_control.nodes.pivot_sequencer:main',
        ],
    },
)

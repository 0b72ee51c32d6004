"""
ament_python package mosts_analysis: recording and offline analysis of MOSTS runs.

rosbag2 tooling (storage, CDR decoding, salvage), the per-mission energy account against the
paper, figures, and the recorder node.
"""
from setuptools import find_packages, setup

package_name = 'mosts_analysis'

setup(
    name=package_name,
    version='0.2.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
    ],
    install_requires=['setuptools'],
    # the fleet's Dask path (energy_fleet --scheduler); pinned in tools/requirements.txt
    extras_require={'dask': ['dask', 'distributed']},
    zip_safe=True,
    maintainer='MOSTS developers',
    maintainer_email='mosts-dev@example.com',
    description=('Recording and offline analysis of MOSTS runs: rosbag2 tooling (storage, CDR '
                 'decoding, salvage), the per-mission energy account against the paper, figures, '
                 'and the recorder node.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'recorder = mosts_analysis.nodes.recorder:main',
            'energy_report = mosts_analysis.energy_report:main',
            'fit_losses = mosts_analysis.fit_cli:main',
            'energy_fleet = mosts_analysis.fleet:main',
            'sim_bag = mosts_analysis.bag_from_batch:main',
            'bag_salvage = mosts_analysis.bag.salvage:main',
            'plot_shift_tracking = mosts_analysis.plots.shift_tracking:main',
            'plot_plan = mosts_analysis.plots.plan:main',
            'plot_spin_loss = mosts_analysis.plots.spin_loss:main',
        ],
    },
)

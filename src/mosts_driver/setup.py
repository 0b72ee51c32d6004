"""
ament_python package mosts_driver.

The MOSTS hardware driver: the serial protocol, its codec and link, and the lifecycle
node bridging the robot microcontroller.
"""
from setuptools import find_packages, setup

package_name = 'mosts_driver'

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
    description=('The MOSTS hardware driver: the serial protocol, its codec and link, '
                 'and the lifecycle node bridging the robot microcontroller.'),
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
            'driver = mosts_driver.nodes.driver:main',
        ],
    },
)

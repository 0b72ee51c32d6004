"""
ament_python package mosts_testing.

Test-only fixtures shared by the MOSTS packages: node processes, ROS domains, test plants.
"""
from setuptools import find_packages, setup

package_name = 'mosts_testing'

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
    description='Test-only fixtures shared by the MOSTS packages: node processes, ROS domains, '
                'test plants.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
        ],
    },
)

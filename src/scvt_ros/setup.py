"""
ament_python package scvt_ros.

The rclpy layer every MOSTS node shares: the node main, QoS and parameter declaration from the
core contract, and the hardware-interface publisher of plant and driver.
"""
from setuptools import find_packages, setup

package_name = 'scvt_ros'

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
    description='The rclpy layer every MOSTS node shares: the node main, QoS and parameter '
                'declaration from the core contract, and the hardware-interface publisher of '
                'plant and driver.',
    license='Apache-2.0',
    tests_require=['pytest'],
    entry_points={
        'console_scripts': [
        ],
    },
)

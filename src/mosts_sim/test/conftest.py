"""
Give each process test module its own ROS_DOMAIN_ID.

Also when pytest runs in this package alone (colcon test): mosts_testing.module_ros_domain_fixture.
"""
from mosts_testing import module_ros_domain_fixture

_module_ros_domain = module_ros_domain_fixture()

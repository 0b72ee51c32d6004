"""pytest configuration for the whole workspace (package tests and test/): each process
test module runs in its own ROS_DOMAIN_ID (mosts_testing.module_ros_domain_fixture;
the packages' test/conftest.py use the same one when pytest runs in a package alone)."""
from mosts_testing import module_ros_domain_fixture

_module_ros_domain = module_ros_domain_fixture()


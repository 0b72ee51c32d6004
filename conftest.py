"""pytest configuration for the whole workspace (package tests and test/).

Process tests give each module its own ROS_DOMAIN_ID (module attribute DOMAIN, from
scvt_control.testing.free_domain_id()). All modules are imported at collection time, so
a module that sets os.environ['ROS_DOMAIN_ID'] at import would leave the LAST module's
domain in force for every rclpy context of this pytest process. This fixture sets the
running module's own domain before any of its fixtures run.
"""
import os

import pytest


@pytest.fixture(autouse=True, scope='module')
def _module_ros_domain(request):
    did = getattr(request.module, 'DOMAIN', None)
    if did is None:
        yield
        return
    old = os.environ.get('ROS_DOMAIN_ID')
    os.environ['ROS_DOMAIN_ID'] = str(did)
    yield
    if old is None:
        os.environ.pop('ROS_DOMAIN_ID', None)
    else:
        os.environ['ROS_DOMAIN_ID'] = old

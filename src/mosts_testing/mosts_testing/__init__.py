"""
Fixtures shared by the MOSTS tests (a test-only package: production code never imports it).

Node processes come from :mod:`mosts_bringup.process`, as the launcher starts them.
"""
from __future__ import annotations

import os
import time

from mosts_bringup.process import (dds_profile, executable_path, free_domain_id,
                                   install_prefix, NodeProcess, ros_env, stop_all, wait_until,
                                   workspace_root)

__all__ = ['NodeProcess', 'executable_path', 'ros_env', 'free_domain_id', 'wait_until',
           'call_service', 'module_ros_domain_fixture', 'stop_all', 'workspace_root',
           'dds_profile', 'install_prefix']


def module_ros_domain_fixture():
    """
    Return an autouse, module-scoped pytest fixture: each test module its own ROS_DOMAIN_ID.

    The domain is the module's attribute DOMAIN (from free_domain_id()), in force while the
    module runs; the previous value is restored after it. All modules are imported at
    collection time, so a module that sets os.environ['ROS_DOMAIN_ID'] at import (or a fixture
    that sets it without restoring it) would otherwise leave its domain in force for the rclpy
    contexts of the modules after it. Used by the workspace's conftest.py and by each package's
    test/conftest.py (so `colcon test`, which runs pytest in the package, gets it too).
    """
    import pytest  # the test-only dependency stays out of the nodes' imports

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

    return _module_ros_domain


def call_service(client, request, wait, timeout: float = 30.0, attempt: float = 4.0):
    """
    Return the response of ``client`` (an rclpy Client) to ``request``; idempotent services only.

    The request is sent again when no response came within ``attempt`` s, until ``timeout`` s.

    ``wait(pred, seconds) -> bool`` waits until ``pred()`` (spinning the client's node if
    no executor thread does). A service's response can be lost on a loaded machine:
    ``wait_for_service`` is true once the server's request reader has matched, and the
    server (rmw_fastrtps) waits only 100 ms for the client's response reader to match
    before it drops the response. A CI run lost a lifecycle get_state response that way
    (no answer in 10 s).
    """
    deadline = time.monotonic() + timeout
    assert client.wait_for_service(timeout_sec=timeout), \
        f'service {client.srv_name} not available in {timeout} s'
    tries = 0
    while True:
        tries += 1
        fut = client.call_async(request)
        left = deadline - time.monotonic()
        if wait(fut.done, max(0.0, min(attempt, left))):
            return fut.result()
        client.remove_pending_request(fut)
        if time.monotonic() >= deadline:
            raise AssertionError(f'service {client.srv_name}: no response in {timeout} s '
                                 f'({tries} requests)')

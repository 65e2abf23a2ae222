"""Test-wide DDS isolation: loopback-only discovery and a per-session domain id.

Graph tests start real node processes through the launcher, which leases its own domain
id; this fixture covers rclpy used directly inside the test process.
"""
import os

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture(scope='session')
def test_domain():
    from quad_bringup.domain import DomainLease
    lease = DomainLease.acquire()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    yield lease.domain_id
    lease.release()

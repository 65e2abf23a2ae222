"""Test-wide DDS isolation, the `graph` marker, and `--load N`.

- Loopback-only discovery and a per-session domain id: graph tests start real node
  processes through the launcher, which leases its own domain id; the `test_domain`
  fixture covers rclpy used directly inside the test process.
- `graph`: tests that start node processes (the launcher, `quad fly`, `quad replay`, a
  graph sweep); they live in tests/graph/, and only they. A module of them sets
  `pytestmark = pytest.mark.graph` or marks each test; a fixture that flies the graph is
  decorated with `graphutil.flies_the_graph`, and every test using it is marked here.
  `-m "not graph"` is the fast inner loop.
- `--load N`: N busy-loop processes beside the whole run, so a test can be seen to pass on a
  busier or slower machine than this one. They stop at the end of the run whatever happens
  (and by themselves if pytest dies: each exits once its parent is gone).
"""
import os
import subprocess
import sys

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

# Spins until its parent (pytest, pid in argv[1]) is gone; checks a few times a second.
BUSY_LOOP = '''
import os, sys, time
parent = int(sys.argv[1])
while os.getppid() == parent:
    end = time.monotonic() + 0.2
    while time.monotonic() < end:
        pass
'''


def pytest_addoption(parser):
    parser.addoption('--load', type=int, default=0, metavar='N',
                     help='run N busy-loop processes beside the tests (a busier machine)')


def pytest_configure(config):
    config.addinivalue_line('markers', 'graph: starts node processes (real DDS); '
                                       'deselect with -m "not graph"')
    n = config.getoption('--load')
    if n < 0:
        raise pytest.UsageError('--load takes a number of processes >= 0')
    config._busy_loops = [
        subprocess.Popen([sys.executable, '-c', BUSY_LOOP, str(os.getpid())]) for _ in range(n)]


def pytest_unconfigure(config):
    for proc in getattr(config, '_busy_loops', []):
        proc.kill()
        proc.wait()


def pytest_report_header(config):
    n = config.getoption('--load')
    return f'load: {n} busy-loop process(es) beside the tests' if n else None


def pytest_collection_modifyitems(items):
    for item in items:
        info = getattr(item, '_fixtureinfo', None)
        defs = info.name2fixturedefs.values() if info is not None else ()
        if any(getattr(d.func, 'flies_the_graph', False) for chain in defs for d in chain):
            item.add_marker(pytest.mark.graph)


@pytest.fixture(scope='session')
def test_domain():
    from quad_bringup.launch.domain import DomainLease
    lease = DomainLease.acquire()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    yield lease.domain_id
    lease.release()

"""A fresh clone's first flight with the compiled kernels (issue 23, docs/performance.md):
from an empty cache, the setup's ahead-of-time step (`python -m quad_msgs_py.jit`, what
ros2_ws/run does when a kernel changed) compiles every kernel; then a graph of one process
per node (seven processes starting at once on this machine's cores) flies, and none of
them compiles anything: the cache after the flight holds exactly the files it held before.
Nothing here is timed (the compile seconds are printed, not judged)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest
from graphutil import fly


def cache_listing(folder) -> dict:
    """{relative path: (size, mtime_ns)} of every file under folder."""
    listing = {}
    for root, _, files in os.walk(folder):
        for name in files:
            path = os.path.join(root, name)
            stat = os.stat(path)
            listing[os.path.relpath(path, folder)] = (stat.st_size, stat.st_mtime_ns)
    return listing


@pytest.mark.graph
def test_first_flight_from_a_clean_cache_loads_what_the_setup_compiled(tmp_path):
    cache = tmp_path / 'numba-cache'
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    env.pop('NUMBA_DISABLE_JIT', None)
    warm = subprocess.run([sys.executable, '-m', 'quad_msgs_py.jit'], env=env,
                          capture_output=True, text=True, timeout=900)
    assert warm.returncode == 0, warm.stderr[-3000:]
    print(warm.stderr.strip())
    before = cache_listing(cache)
    kernel_files = [p for p in before if p.endswith('.nbc')]
    # every package with kernels has its compiled code in the cache
    for package in ('quad_plant', 'quad_smc', 'quad_observers'):
        assert any(p.startswith(package) for p in kernel_files), (package, sorted(before))

    run = fly(tmp_path / 'run', '--layout', 'processes', '--duration', '1', env=env)
    assert run['score']['outcome'] == 'completed', run['score']
    assert set(run['score']['mse']) >= {'mlnn', 'shlnn', 'ekf', 'smo'}
    assert cache_listing(cache) == before, 'a node compiled a kernel the setup had not'

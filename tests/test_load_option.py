"""`pytest --load N` (tests/conftest.py): the busy loops run beside the tests and never
outlive pytest."""
from __future__ import annotations

import os
import subprocess
import sys
import time

from conftest import BUSY_LOOP


def test_load_processes_run_beside_the_tests(request):
    loops = request.config._busy_loops
    assert len(loops) == request.config.getoption('--load')
    assert all(proc.poll() is None for proc in loops)


def test_a_busy_loop_exits_once_its_parent_is_gone():
    """The parent starts a busy loop, prints its pid and exits at once (as a killed pytest
    would), even before the loop has started: the loop notices and ends."""
    parent = subprocess.run(
        [sys.executable, '-c', 'import subprocess, sys; '
         'import os; '
         f'print(subprocess.Popen([sys.executable, "-c", {BUSY_LOOP!r}, str(os.getpid())], '
         'stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).pid)'],
        capture_output=True, text=True, check=True, timeout=60)
    pid = int(parent.stdout)
    deadline = time.monotonic() + 30          # a hang watchdog, not a speed claim
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        try:
            with open(f'/proc/{pid}/stat') as f:
                if f.read().split(')')[-1].split()[0] == 'Z':
                    return
        except OSError:
            return
        time.sleep(0.05)
    os.kill(pid, 9)
    raise AssertionError('the busy loop outlived its parent')

"""One source for the numerics (issue 23, docs/performance.md "Compiled kernels"): the
compiled kernels are the very Python functions numba compiles, so running them uncompiled
(NUMBA_DISABLE_JIT=1, in a child process) gives the same numbers, bit for bit, for every
core on the golden inputs: the plant, the controller and the four built-in observers."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
from goldenutil import replay_cores

from quad_msgs_py import jit

STEPS = 300


def test_the_kernels_are_compiled_here():
    assert not jit.DISABLED
    from quad_plant.dynamics import accelerations_of
    assert hasattr(accelerations_of, 'signatures')     # a numba dispatcher


def test_every_core_gives_the_same_bits_uncompiled(tmp_path):
    compiled = replay_cores('A', STEPS)
    env = dict(os.environ, NUMBA_DISABLE_JIT='1')
    script = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                          'goldenutil.py')
    subprocess.run([sys.executable, script, 'A', str(STEPS), str(tmp_path / 'python.npz')],
                   env=env, check=True, timeout=900)
    with np.load(tmp_path / 'python.npz') as uncompiled:
        assert set(uncompiled.files) == set(compiled)
        for key, values in compiled.items():
            assert values.shape[0] == STEPS, key
            assert np.array_equal(values, uncompiled[key]), (
                f'{key}: compiled and uncompiled differ by up to '
                f'{np.max(np.abs(values - uncompiled[key])):.3g}')

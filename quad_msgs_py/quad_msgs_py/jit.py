"""The compiled numerics' one decorator (issue 23, docs/performance.md "Compiled kernels").

Every step kernel of the cores (plant, controller, observers) and of the message
conversions' rotation math (quad_msgs_py.rotations) is a plain Python function
decorated with `kernel`: numba compiles that very function, so there is one source of the
equations. With NUMBA_DISABLE_JIT=1 in the environment `kernel` returns the function as it
is and the same code runs as Python (slowly; the tests use it to check the one source).

Options, the same for every kernel:
- cache=True: the machine code is kept on disk (NUMBA_CACHE_DIR, which ros2_ws/env.sh points
  at ros2_ws/.numba-cache), so a node's start-up loads it instead of compiling; the setup
  in ros2_ws/run compiles every kernel ahead (`python -m quad_msgs_py.jit`).
- no fastmath: LLVM keeps IEEE semantics and the written order of every operation (no
  reassociation, no fused multiply-add), so a kernel gives the same numbers on any x86_64
  CPU; ros2_ws/env.sh also pins the code generation target (NUMBA_CPU_NAME).
- error_model 'python' (numba's default): a float division by zero raises
  ZeroDivisionError as the uncompiled function does.
"""
from __future__ import annotations

import importlib
import os
import sys
import time

import numba

#: Every module of the project that defines kernels, each with a `warm_kernels()` that
#: calls its kernels once with the argument types the cores use (so that what `warm`
#: compiles is what a flight runs).
KERNEL_MODULES = (
    'quad_msgs_py.rotations',          # the message conversions' rotation math
    'quad_plant.dynamics',             # eq. (1)
    'quad_plant.mixing',               # U <-> rotor speeds, Omega
    'quad_plant.angles',               # the angle wrap of the errors
    'quad_plant.wind',                 # the Dryden gust's filter step
    'quad_plant.plant',                # the plant's step: actuator, RK4, ground, envelope
    'quad_smc.controller',             # eq. (30)-(36) with the x-y loop
    'quad_observers.smo',
    'quad_observers.nn_kernels',       # MLNN and SHLNN: eq. (10)-(18)
    'quad_observers.ekf_kernels',
)

#: True when NUMBA_DISABLE_JIT is set: the kernels are the plain Python functions.
DISABLED = bool(int(os.environ.get('NUMBA_DISABLE_JIT', '0') or 0))


def kernel(function):
    """`function` compiled by numba with the project's options (module docstring)."""
    return numba.njit(cache=True, nogil=True)(function)


def warm(modules=KERNEL_MODULES, out=sys.stderr) -> float:
    """Compile (or load from the cache) the kernels of `modules` by calling each one's
    `warm_kernels()`; returns the seconds it took."""
    t0 = time.perf_counter()
    for name in modules:
        importlib.import_module(name).warm_kernels()
    seconds = time.perf_counter() - t0
    if out is not None:
        print(f'quad_msgs_py.jit: {len(modules)} kernel modules ready in {seconds:.1f} s '
              f"(cache {os.environ.get('NUMBA_CACHE_DIR') or 'beside the sources'})", file=out)
    return seconds


if __name__ == '__main__':
    warm()

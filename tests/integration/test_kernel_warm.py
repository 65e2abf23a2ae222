"""What `python -m quad_msgs_py.jit` compiles ahead is what a flight runs (issue 23): after
`warm()`, flights of every built-in core (the plant, the controller, the four observers and
the oracle, in-process with a bag and on the lean path, and through every node's codecs)
compile no new specialization of any kernel, so no node compiles while the graph waits."""
from __future__ import annotations

import copy
import importlib

import numba
from numba.core.registry import CPUDispatcher

from quad_bringup.config import resolve
from quad_bringup.engine.inprocess import fly
from quad_bringup.evaluate.score import score_bag
from quad_msgs_py import jit


def kernels() -> dict:
    found = {}
    for name in jit.KERNEL_MODULES:
        module = importlib.import_module(name)
        for attr, value in vars(module).items():
            if isinstance(value, CPUDispatcher):
                found[f'{name}.{attr}'] = value
    return found


def test_warm_compiles_every_specialization_a_flight_uses(tmp_path):
    assert numba.config.DISABLE_JIT == 0
    jit.warm(out=None)
    every = kernels()
    assert len(every) >= 20, sorted(every)
    before = {name: list(d.signatures) for name, d in every.items()}
    cfg = resolve(None, ['run.truth_oracle=true'], duration_s=1.0)
    fly(copy.deepcopy(cfg), tmp_path / 'flight')                  # CDR, bag
    score_bag(tmp_path / 'flight')                                # the bulk decoder
    fly(copy.deepcopy(cfg))                                       # lean
    for case in ('B', 'C'):
        fly(resolve(None, [], case=case, duration_s=0.5))
    after = {name: list(d.signatures) for name, d in every.items()}
    grown = {name: after[name][len(before[name]):] for name in every
             if after[name] != before[name]}
    assert grown == {}, f'compiled during the flights, not by warm(): {grown}'

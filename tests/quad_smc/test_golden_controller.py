"""The sliding mode controller against its golden open-loop data (tests/data/golden, issue 12).

tests/data/golden/make_golden.py froze the controller as it was before the faster kernels
of issue 12: for each case it stored the estimate fed at each step k (with t = k / rate_hz)
and the U, rotor command and reference the controller returned. Here the controller is
rebuilt from the stored configuration and replayed open loop on those estimates; every
step's outputs must agree within 1e-12 (relative to max(1, |value|)), and whether they are
bit-identical is printed (run with -s to see it) and recorded in the test's user properties.
"""
from __future__ import annotations

import numpy as np
import pytest
from goldenutil import CASES, assert_matches_golden, load_case

from quad_smc.controller import SlidingModeController, controller_model

KEYS = ('U', 'rotor_cmd', 'reference')
SHAPES = {'U': (4,), 'rotor_cmd': (4,), 'reference': (12,)}


def replay(cfg: dict, estimates: np.ndarray) -> dict:
    """The controller open loop on the stored estimates: {key: (n, ...) array of outputs}."""
    rate = float(cfg['run']['rate_hz'])
    controller = SlidingModeController(cfg['controller'], controller_model(cfg), 1.0 / rate)
    outs = [controller.step(k / rate, estimates[k]) for k in range(len(estimates))]
    for out in outs:
        for key in KEYS:
            value = getattr(out, key)
            assert isinstance(value, np.ndarray) and value.dtype == np.float64, key
            assert value.shape == SHAPES[key], key
    return {key: np.array([getattr(o, key) for o in outs]) for key in KEYS}


@pytest.mark.parametrize('case', CASES)
def test_controller_matches_golden(case, record_property):
    cfg, golden = load_case(case)
    out = replay(cfg, golden['controller_estimate'])
    assert_matches_golden(f'case {case} controller', {f'controller_{k}': out[k] for k in KEYS},
                          golden, record_property)

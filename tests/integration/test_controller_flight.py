"""The sliding mode controller flying the paper's reference (Section IV) through the in-process
engine, on the true state (`controller.feedback=truth`, `run.truth_oracle=true`,
`run.observers=[smo]`), without wind or noise. Its unit tests (step responses, tilt limit,
torque scaling): tests/quad_smc/test_controller.py.
"""
from __future__ import annotations

import numpy as np

from quad_bringup.config import resolve
from quad_bringup.engine.inprocess import fly

TRUTH_LOOP = ['plant.wind.enabled=false', 'plant.noise.enabled=false',
              'controller.feedback=truth', 'run.truth_oracle=true', 'run.observers=[smo]']


def test_paper_reference_flown_with_truth_feedback():
    """The full 100 s flight of Section IV on the true state, no wind, no noise."""
    rec = fly(resolve(sets=TRUTH_LOOP))
    assert rec.outcome == 'completed', rec.reason
    assert len(rec.t) == 20000
    for t, (x, y, z, zd) in {0.0: (1, 1, 0, 0.3), 25.0: (1, 1, 7.5, 0.3),
                             50.0: (0, 0, 15, -0.25), 70.0: (0, 0, 10, -0.25),
                             95.0: (0, 0, 5, 0)}.items():
        k = int(round(t * 200))
        np.testing.assert_allclose(rec.reference[k, [0, 2, 4, 5, 10]], [x, y, z, zd, 0.0],
                                   atol=1e-12)
    err = rec.truth - rec.reference
    # Measured: |x - x_d| <= 0.0123 m, |y - y_d| <= 0.0040 m on 10-49 s; the z ramp is
    # tracked to 1e-9 m (the integral inside sat(s5) removes the ramp lag), yaw 1e-8 rad.
    window = (rec.t >= 10) & (rec.t < 49)
    assert np.abs(err[window][:, [0, 2]]).max() < 0.05
    assert np.abs(err[window][:, 4]).max() < 1e-3
    assert np.abs(err[:, 10]).max() < 1e-3
    # Final hover at (0, 0, 5): U1 = m g within 1 % (measured within 4e-6).
    mg = 0.65 * 9.81
    final = rec.t >= 95
    np.testing.assert_allclose(rec.control[final, 0], mg, rtol=0.01)
    assert np.abs(err[final][:, [0, 2, 4]]).max() < 0.02          # measured 0.0041 m

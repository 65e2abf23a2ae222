"""quad_bringup.evaluate.plot without a flight: angle errors wrapped, estimates plotted without
truth, errors for what is not a bag. The figures of a real flight on the node graph:
tests/graph/test_plot_graph.py.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from evalutil import png_size

from quad_bringup.evaluate import plot as P
from quad_bringup.evaluate.flightdata import FlightData, ScoreError


def _synthetic(n=50, truth=True):
    """FlightData without a bag: psi crosses +-pi, the estimate sits on the other side."""
    data = FlightData.__new__(FlightData)
    data.bag_path, data.problems, data.events, data.feedback = None, [], [], [(0, 'ekf')]
    data.run = {'case': 'B', 'seed': 42, 'config': {'run': {'rate_hz': 100.0,
                                                            'observers': ['ekf']}}}
    stamps = [round(k * 1e9 / 100) for k in range(n)]
    x_true, x_est = np.zeros(12), np.zeros(12)
    x_true[10], x_est[10] = math.pi - 0.01, -math.pi + 0.02     # wrapped error: -0.03 rad
    x_true[0], x_est[0] = 1.0, 0.75
    data.truth = {s: x_true for s in stamps} if truth else {}
    data.estimates = {'ekf': {s: x_est for s in stamps}}
    data.measurement, data.reference, data.control = {}, {}, {}
    return data


def test_angle_errors_are_wrapped():
    spec = P.figure_spec(P.build_figures(_synthetic())['errors'])
    x_err = spec['axes'][0]['lines']['ekf'][1]
    psi_err = spec['axes'][5]['lines']['ekf'][1]
    np.testing.assert_allclose(x_err, 0.25, atol=1e-12)
    np.testing.assert_allclose(psi_err, -0.03, atol=1e-9)
    assert spec['title'].startswith('Case B, seed 42: ')


def test_no_truth_still_plots_estimates(tmp_path):
    data = _synthetic(truth=False)
    specs = {k: P.figure_spec(f) for k, f in P.build_figures(data).items()}
    assert specs['states']['legend'] == ['ekf']
    assert specs['errors']['legend'] == []
    paths = P.plot_flight(data, tmp_path)
    assert [p.name for p in paths] == [f'{n}.png' for n in P.FIGURE_NAMES]
    assert all(png_size(p) for p in paths)


def test_not_a_bag_raises_score_error(tmp_path):
    with pytest.raises(ScoreError, match='does not exist'):
        P.plot_bag(tmp_path / 'missing', tmp_path / 'out')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(ScoreError, match='not a bag'):
        P.plot_bag(tmp_path / 'empty', tmp_path / 'out')
    (tmp_path / 'x.mcap').write_text(json.dumps({'not': 'mcap'}))
    with pytest.raises(ScoreError, match='not an MCAP file'):
        P.figure_specs(tmp_path / 'x.mcap')
    assert not (tmp_path / 'out').exists()

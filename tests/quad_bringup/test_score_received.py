"""FlightData.receiving: a flight's messages scored as they are sent, through the bag
reader's per-message path, so a received message the scorer cannot take is handled as in a
bag (skipped, counted, said), without a flight."""
from __future__ import annotations

import numpy as np
import pytest
from std_msgs.msg import String

from quad_msgs_py import convert as C
from quad_msgs_py import topics as T
from quad_bringup.config import resolve
from quad_bringup.evaluate.flightdata import FlightData, ScoreError
from quad_bringup.evaluate.score import score_received

RATE = 200


@pytest.fixture(scope='module')
def cfg():
    return resolve(None, ['run.observers=[smo]', 'controller.feedback=smo'], duration_s=0.02)


def _send(data, k, smo_offset=0.01, with_truth=True):
    stamp = C.stamp_ns(k, RATE)
    state = np.zeros(12)
    state[4] = 1.0 + 0.001 * k
    if with_truth:
        data.add_message(T.TRUTH, C.state_to_odometry(state, stamp), stamp)
    data.add_message(T.MEASUREMENT, C.measurement_to_msg(state[0::2], stamp, np.full(6, 0.01)), stamp)
    data.add_message(T.WIND, C.wind_to_msg(np.zeros(3), stamp), stamp)   # not scored
    data.add_message(T.estimate_topic('smo'), C.state_to_odometry(state + smo_offset, stamp),
                     stamp)
    data.add_message(T.CONTROL, C.control_to_wrench(np.array([10.0, 0, 0, 0]), stamp), stamp)
    data.add_message(T.REFERENCE, C.state_to_odometry(state, stamp), stamp)


def test_a_clean_flight(cfg):
    data = FlightData.receiving(cfg)
    data.add_message(T.FEEDBACK, String(data='smo'), 0)
    for k in range(4):
        _send(data, k)
    score = score_received(data)
    assert 'problems' not in score
    assert score['steps'] == 4 and score['outcome'] == 'completed'
    assert score['case'] == 'A' and score['feedback'] == 'smo'
    assert score['mse']['smo']['x'] == pytest.approx(1e-4, rel=1e-12)
    assert score['mse']['smo']['n'] == 4
    assert data.feedback == [(0, 'smo')]


def test_undecodable_wrong_type_and_foreign_stamps_are_problems_as_in_a_bag(cfg):
    data = FlightData.receiving(cfg)
    for k in range(4):
        _send(data, k)
    bad = C.state_to_odometry(np.zeros(12), C.stamp_ns(4, RATE))
    bad.pose.pose.position.x = float('nan')                    # the converter refuses it
    data.add_message(T.estimate_topic('smo'), bad, C.stamp_ns(4, RATE))
    data.add_message(T.DIAGNOSTICS, String(data='not diagnostics'), 0)
    late = C.stamp_ns(9, RATE)                                 # no truth at this stamp
    data.add_message(T.CONTROL, C.control_to_wrench(np.zeros(4), late), late)
    score = score_received(data)
    problems = score['problems']
    assert problems[0] == ('/diagnostics has type std_msgs/msg/String, not '
                           'diagnostic_msgs/msg/DiagnosticArray: its messages were skipped')
    assert problems[1].startswith('1 messages could not be decoded and were skipped '
                                  '(/observers/smo/estimate: 1; first: /observers/smo/'
                                  'estimate: Odometry')
    assert problems[2] == ("1 messages stamped outside the flight's steps (no /quad/truth "
                           'at their stamp) were ignored')
    assert len(problems) == 3 and score['steps'] == 4 and score['mse']['smo']['n'] == 4


def test_nothing_to_score_is_an_aborted_score_with_the_reason(cfg):
    data = FlightData.receiving(cfg)
    data.add_message(T.WIND, C.wind_to_msg(np.zeros(3), 0), 0)
    with pytest.raises(ScoreError, match="the flight's messages: nothing to score: not a "
                                         'quadsitl flight'):
        data.finish()
    score = score_received(data)
    assert score['outcome'] == 'aborted' and score['steps'] == 0 and score['mse'] == {}
    assert score['case'] == 'A' and score['duration_s'] == 0.02
    assert 'nothing to score' in score['problems'][0]


def test_without_truth_the_missing_truth_is_said(cfg):
    data = FlightData.receiving(cfg)
    for k in range(3):
        _send(data, k, with_truth=False)
    score = score_received(data)
    assert score['mse'] == {} and score['steps'] == 3
    assert score['problems'] == ['no /quad/truth messages: nothing to score against, no MSE '
                                 'and no tracking RMSE']

"""quad_msgs_py.round_trip against the codecs: every value bit for bit what decode(encode(.))
gives, and the same MessageError for what the encoders refuse (issue 23's lean path)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_msgs_py import round_trip as R
from quad_msgs_py import wire as W
from quad_msgs_py.convert import MessageError


def states(rng, n):
    x = rng.normal(size=(n, 12)) * 5.0
    # angles over every range the flights meet, the gimbal's neighbourhood included
    x[:, 6] = rng.uniform(-math.pi, math.pi, n)
    x[:, 8] = rng.uniform(-1.5707, 1.5707, n)
    x[:, 10] = rng.uniform(-4.0, 4.0, n)
    return x


def test_odometry_measurement_rotors_control_equal_the_codecs_bit_for_bit():
    rng = np.random.default_rng(23)
    variances = np.full(6, 0.01)
    for x in states(rng, 3000):
        assert np.array_equal(R.odometry(x), W.decode_odometry(W.encode_odometry(x, 5)))
        y = x[[0, 2, 4, 6, 8, 10]]
        assert np.array_equal(R.measurement(y, variances),
                              W.decode_measurement(W.encode_measurement(y, 5, variances)))
        omega, thrust, U = x[:4] + 400.0, x[4:8], x[8:12]
        assert np.array_equal(R.rotors(omega, thrust),
                              W.decode_rotors(W.encode_rotors(omega, thrust, 5)))
        assert np.array_equal(R.control(U), W.decode_control(W.encode_control(U, 5)))


@pytest.mark.parametrize('bad', [math.nan, math.inf])
def test_a_value_the_encoder_refuses_is_refused_alike(bad):
    x = np.zeros(12)
    x[3] = bad
    for lean, codec in ((lambda: R.odometry(x), lambda: W.encode_odometry(x, 0)),
                        (lambda: R.control(x[:4]), lambda: W.encode_control(x[:4], 0)),
                        (lambda: R.rotors(x[:4], np.ones(4)),
                         lambda: W.encode_rotors(x[:4], np.ones(4), 0)),
                        (lambda: R.measurement(x[:6], np.ones(6)),
                         lambda: W.encode_measurement(x[:6], 0, np.ones(6)))):
        with pytest.raises(MessageError) as lean_error:
            lean()
        with pytest.raises(MessageError) as codec_error:
            codec()
        assert str(lean_error.value) == str(codec_error.value)
    with pytest.raises(MessageError, match='shape'):
        R.odometry(np.zeros(11))


def test_values_off_the_fast_path_give_the_same_bits():
    """Lists, strided and read-only arrays, a state whose twist overflows to inf, the
    gimbal: the checked path, with the codecs' numbers or their error."""
    rng = np.random.default_rng(7)
    x = states(rng, 1)[0]
    strided = np.repeat(x, 2)[::2]
    frozen = x.copy()
    frozen.setflags(write=False)
    expected = W.decode_odometry(W.encode_odometry(x, 5))
    for value in (x.tolist(), strided, frozen):
        assert np.array_equal(R.odometry(value), expected)
    huge = x.copy()
    huge[[6, 8, 10]] = 0.0, 0.0, math.pi / 4           # R^T v of a finite v overflows
    huge[1] = huge[3] = 1.7e308
    with pytest.raises(MessageError) as lean_error:
        R.odometry(huge)
    with pytest.raises(MessageError) as codec_error:
        W.decode_odometry(W.encode_odometry(huge, 5))
    assert str(lean_error.value) == str(codec_error.value)
    gimbal = x.copy()
    gimbal[8] = math.pi / 2
    try:
        codec = W.decode_odometry(W.encode_odometry(gimbal, 5))
    except MessageError as exc:
        with pytest.raises(MessageError, match='gimbal'):
            R.odometry(gimbal)
        assert 'gimbal' in str(exc)
    else:
        assert np.array_equal(R.odometry(gimbal), codec)

"""quad_plant.angles.wrap_angle_error: the one numeric angle wrap of the cores, scoring and
plots, bit for bit the forms it replaced (math for scalars, numpy for arrays)."""
import math

import numpy as np
import pytest

from quad_plant.angles import wrap_angle_error

PI = math.pi
EDGES = [0.0, -0.0, PI, -PI, math.nextafter(PI, 4.0), math.nextafter(-PI, -4.0), 2 * PI,
         -2 * PI, 3 * PI, -3 * PI, PI / 2, -PI / 2, 1.0 + 20 * PI, -1.0 - 20 * PI, 1e6,
         -1e6, 1e15, 7.0, -7.0, 1e-300]


def _same_bits(a, b) -> bool:
    return np.asarray(a, float).tobytes() == np.asarray(b, float).tobytes()


@pytest.mark.parametrize('a', EDGES)
def test_scalar_is_math_atan2_bit_for_bit(a):
    w = wrap_angle_error(a)
    assert type(w) is float
    assert _same_bits(w, math.atan2(math.sin(a), math.cos(a))), (a, w)
    assert -PI <= w <= PI
    # the same angle: w - a is a whole number of turns (up to the rounding of sin, cos)
    turns = (w - a) / (2 * PI)
    assert abs(turns - round(turns)) < 1e-9 * max(1.0, abs(a))


def test_numpy_scalar_takes_the_math_path():
    """Elements of arrays (numpy float64) wrap as Python floats, as the EKF and the MLNN
    always did (innovation[PSI], e[5])."""
    rng = np.random.default_rng(3)
    for a in rng.uniform(-50, 50, 2000).astype(np.float64):
        assert _same_bits(wrap_angle_error(a), math.atan2(math.sin(a), math.cos(a)))


def test_array_is_numpy_arctan2_bit_for_bit():
    rng = np.random.default_rng(2)
    a = np.concatenate([rng.uniform(-1e4, 1e4, 20000), rng.normal(0, 1, 2000), EDGES])
    w = wrap_angle_error(a)
    assert isinstance(w, np.ndarray) and w.shape == a.shape
    assert _same_bits(w, np.arctan2(np.sin(a), np.cos(a)))
    assert np.all((w >= -PI) & (w <= PI))
    # slices and columns (how scoring and plots call it) too
    m = a[:21000].reshape(-1, 3)
    assert _same_bits(wrap_angle_error(m[:, 1]), np.arctan2(np.sin(m[:, 1]), np.cos(m[:, 1])))


def test_edges():
    assert wrap_angle_error(PI) == PI
    assert wrap_angle_error(-PI) == -PI          # atan2's sign: -pi stays -pi
    assert wrap_angle_error(0.0) == 0.0
    assert wrap_angle_error(2 * PI) == pytest.approx(0.0, abs=1e-15)
    assert wrap_angle_error(3 * PI) == pytest.approx(PI, abs=1e-15)
    assert wrap_angle_error(PI + 0.5) == pytest.approx(-PI + 0.5, abs=1e-15)
    assert wrap_angle_error(-PI - 0.5) == pytest.approx(PI - 0.5, abs=1e-15)
    assert wrap_angle_error(1.0 + 20 * PI) == pytest.approx(1.0, abs=1e-13)


def test_non_finite_as_before():
    """NaN passes through; a scalar infinity raises math's ValueError and an array one
    gives NaN (what the copies did: the guards against non-finite values are elsewhere)."""
    assert math.isnan(wrap_angle_error(math.nan))
    for inf in (math.inf, -math.inf):
        with pytest.raises(ValueError):
            wrap_angle_error(inf)
    with np.errstate(invalid='ignore'):
        w = wrap_angle_error(np.array([0.5, math.nan, math.inf]))
    assert w[0] == np.arctan2(np.sin(0.5), np.cos(0.5)) and np.all(np.isnan(w[1:]))

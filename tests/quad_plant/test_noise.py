"""Tests of the held Gaussian measurement noise (quad_plant.noise).

Paper case (Section IV): variance 0.01 on six outputs, held 0.1 s = 20 steps at 200 Hz.
Statistical checks use 4 standard errors: the held values of distinct epochs are
independent draws, so mean(x^2) has standard error var * sqrt(2 / epochs) and mean(x) has
sqrt(var / epochs).  Seeds are fixed and were not chosen to pass.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_plant.noise import HeldGaussianNoise, hold_steps_for

N_SE = 4.0
PAPER_VARIANCE = [0.01] * 6


def run(noise: HeldGaussianNoise, steps: int) -> np.ndarray:
    return np.array([noise.sample(k) for k in range(steps)])


def test_held_within_each_window_and_changing_at_epochs():
    hold = 20
    noise = HeldGaussianNoise(PAPER_VARIANCE, hold, np.random.default_rng(1))
    values = run(noise, 50 * hold + 7)          # ends inside a partial window
    epochs = np.arange(values.shape[0]) // hold
    for e in range(epochs[-1] + 1):
        window = values[epochs == e]
        assert np.array_equal(window, np.broadcast_to(window[0], window.shape)), e
    starts = values[::hold]
    assert np.all(starts[1:] != starts[:-1])     # every channel changes at every epoch
    # Changes happen only at k % hold == 0.
    changed = np.any(values[1:] != values[:-1], axis=1)
    assert np.array_equal(np.flatnonzero(changed) + 1, np.arange(hold, values.shape[0], hold))
    assert [noise.is_epoch_start(k) for k in range(3 * hold)] == \
        [k % hold == 0 for k in range(3 * hold)]


def test_hold_of_one_step_draws_every_step():
    noise = HeldGaussianNoise([1.0, 2.0], 1, np.random.default_rng(4))
    values = run(noise, 100)
    assert np.all(values[1:] != values[:-1])


def test_sample_variance_of_held_values_within_4_standard_errors():
    variance = np.array([0.01, 0.04, 1.0, 2.5, 0.0])
    hold, epochs = 5, 40000
    noise = HeldGaussianNoise(variance, hold, np.random.default_rng(2))
    held = run(noise, hold * epochs)[::hold]    # one value per epoch: independent draws
    assert held.shape == (epochs, variance.size)
    mean_square = np.mean(held ** 2, axis=0)
    mean = np.mean(held, axis=0)
    se_mean_square = variance * math.sqrt(2.0 / epochs)
    se_mean = np.sqrt(variance / epochs)
    assert np.all(np.abs(mean_square - variance) <= N_SE * se_mean_square), (mean_square, variance)
    assert np.all(np.abs(mean) <= N_SE * se_mean), mean
    assert np.all(held[:, -1] == 0)             # zero variance: exactly zero
    # Channels are independent: sample correlation of each pair within 4 SE = 4 / sqrt(epochs).
    corr = np.corrcoef(held[:, :-1].T)
    off_diagonal = corr[~np.eye(corr.shape[0], dtype=bool)]
    assert np.all(np.abs(off_diagonal) < N_SE / math.sqrt(epochs)), corr


def test_same_seed_same_values_different_seed_different():
    a = run(HeldGaussianNoise(PAPER_VARIANCE, 20, np.random.default_rng(1)), 400)
    b = run(HeldGaussianNoise(PAPER_VARIANCE, 20, np.random.default_rng(1)), 400)
    c = run(HeldGaussianNoise(PAPER_VARIANCE, 20, np.random.default_rng(2)), 400)
    assert np.array_equal(a, b)
    assert not np.any(a == c)


def test_value_depends_only_on_seed_and_epoch():
    """Repeating k or skipping steps inside an epoch does not change later values."""
    hold = 20
    reference = run(HeldGaussianNoise(PAPER_VARIANCE, hold, np.random.default_rng(9)), 200)
    noise = HeldGaussianNoise(PAPER_VARIANCE, hold, np.random.default_rng(9))
    for k in (0, 0, 3, 19, 20, 20, 25, 40, 59, 60, 61, 80, 99, 100, 120, 140, 160, 180, 199):
        assert np.array_equal(noise.sample(k), reference[k]), k


def test_returned_value_is_a_copy():
    noise = HeldGaussianNoise([1.0], 10, np.random.default_rng(0))
    first = noise.sample(0)
    first[0] = 1e9
    assert noise.sample(1)[0] != 1e9


def test_out_of_order_calls_are_rejected():
    noise = HeldGaussianNoise(PAPER_VARIANCE, 20, np.random.default_rng(1))
    noise.sample(0)
    noise.sample(5)
    with pytest.raises(ValueError, match='backwards'):
        noise.sample(4)
    with pytest.raises(ValueError, match='skips hold epoch'):
        noise.sample(40)                         # epoch 1 (k = 20..39) never sampled
    noise.sample(20)                             # still usable after a rejected call
    fresh = HeldGaussianNoise(PAPER_VARIANCE, 20, np.random.default_rng(1))
    with pytest.raises(ValueError, match='skips hold epoch'):
        fresh.sample(20)                         # must start in epoch 0
    with pytest.raises(ValueError, match='>= 0'):
        fresh.sample(-1)
    with pytest.raises(ValueError, match='integer'):
        fresh.sample(1.0)


def test_hold_steps_for_accepts_integer_products():
    assert hold_steps_for(0.1, 200.0) == 20      # the paper's hold at the default rate
    assert hold_steps_for(0.1, 1000.0) == 100
    assert hold_steps_for(0.1, 30.0) == 3        # 0.1 * 30 = 3.0000000000000004
    assert hold_steps_for(0.005, 200.0) == 1     # hold of one step
    assert isinstance(hold_steps_for(0.1, 200.0), int)


@pytest.mark.parametrize('hold_s, rate_hz', [(0.1, 333.0), (0.1, 30.0000001), (0.1, 5.0),
                                             (0.001, 200.0), (0.1, 0.0), (0.0, 200.0),
                                             (-0.1, 200.0), (float('nan'), 200.0),
                                             (0.1, float('inf'))])
def test_hold_steps_for_rejects_rates_that_do_not_divide_the_hold(hold_s, rate_hz):
    with pytest.raises(ValueError, match='hold|rate'):
        hold_steps_for(hold_s, rate_hz)


def test_constructor_validation():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match='hold_steps'):
        HeldGaussianNoise([0.01], 0, rng)
    with pytest.raises(ValueError, match='hold_steps'):
        HeldGaussianNoise([0.01], 2.5, rng)
    with pytest.raises(ValueError, match='variance'):
        HeldGaussianNoise([0.01, -1.0], 20, rng)
    with pytest.raises(ValueError, match='variance'):
        HeldGaussianNoise([[0.01]], 20, rng)
    with pytest.raises(ValueError, match='variance'):
        HeldGaussianNoise([float('nan')], 20, rng)
    with pytest.raises(TypeError, match='Generator'):
        HeldGaussianNoise([0.01], 20, 1)
    noise = HeldGaussianNoise(np.array([0.01, 0.02]), np.int64(20), rng)
    assert noise.hold_steps == 20 and noise.channels == 2
    np.testing.assert_array_equal(noise.variance, [0.01, 0.02])

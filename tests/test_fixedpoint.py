"""fixedpoint.py against plain Python integer arithmetic (hypothesis), overflow edges included."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from snncompile.ir import fixedpoint as fx

ints = st.integers(min_value=-(2**40), max_value=2**40)
bits = st.integers(min_value=2, max_value=32)


@given(ints, bits)
def test_wrap_matches_twos_complement(x, n):
    expected = ((x + 2 ** (n - 1)) % 2**n) - 2 ** (n - 1)
    assert int(fx.wrap(np.array([x]), n)[0]) == expected


@given(ints, bits)
def test_saturate_matches_clamp(x, n):
    limit = 2 ** (n - 1) - 1
    assert int(fx.saturate(np.array([x]), n)[0]) == max(-limit, min(limit, x))
    assert fx.saturation_count(np.array([x]), n) == int(abs(x) > limit)


@given(st.integers(min_value=-(2**23), max_value=2**23), st.integers(min_value=0, max_value=4095))
def test_decay_truncates_the_magnitude(v, d):
    magnitude = (abs(v) * (4096 - d)) // 4096
    assert int(fx.decay(np.array([v]), d)[0]) == (magnitude if v >= 0 else -magnitude)


def test_decay_edges():
    assert fx.decay(np.array([5, -5]), 0).tolist() == [5, -5]  # no leak
    assert fx.decay(np.array([2**23 - 1, -(2**23 - 1)]), 4096).tolist() == [0, 0]
    assert fx.decay(np.array([1, -1]), 1).tolist() == [0, 0]  # truncation toward zero
    assert fx.decay_constant(0.999) == 4 and fx.effective_beta(4) == pytest.approx(0.99902, 1e-5)


@given(st.floats(min_value=-1e6, max_value=1e6, allow_nan=False))
def test_round_half_away_from_zero(x):
    r = int(fx.round_to_int(np.array([x]))[0])
    assert abs(r - x) <= 0.5 and (abs(r - x) < 0.5 or abs(r) > abs(x))


@given(st.integers(min_value=-(2**20), max_value=2**20), st.integers(min_value=-8, max_value=8))
def test_shift_is_multiply_or_floor_divide(x, k):
    assert int(fx.shift(np.array([x]), k)[0]) == (x * 2**k if k >= 0 else x // 2 ** (-k))


@given(st.integers(min_value=-4095 * 2**7, max_value=4095 * 2**7))
def test_mant_exp_encoding_is_close_and_in_range(x):
    mant, exp = fx.encode_mant_exp(np.array([x]), 13, 3)
    assert abs(int(mant[0])) <= 4095 and 0 <= int(exp[0]) <= 7
    assert abs(int(mant[0]) * 2 ** int(exp[0]) - x) <= 2 ** int(exp[0]) / 2


def test_mant_exp_encoding_saturates_beyond_its_range():
    mant, exp = fx.encode_mant_exp(np.array([10**7, -(10**7)]), 13, 3)
    assert mant.tolist() == [4095, -4095] and exp.tolist() == [7, 7]


def test_lif_step_subtract_reset_and_saturation():
    v, s = np.array([0, 100, 2**23 - 10]), np.array([0, 1, 0])
    v2, s2, sat = fx.lif_step(v, s, np.array([50, 50, 100]), 0, 64, "subtract", 24)
    assert v2.tolist() == [50, 100 + 50 - 64, 2**23 - 1] and s2.tolist() == [0, 1, 1]
    assert sat == 1
    v3, _, _ = fx.lif_step(np.array([100]), np.array([1]), np.array([7]), 0, 64, "zero", 24)
    assert v3.tolist() == [7]

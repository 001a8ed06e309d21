"""splitmix64: the published reference outputs, bijectivity and avalanche."""

from __future__ import annotations

import numpy as np
import pytest

from anisph.core.hashing import splitmix64

MASK = (1 << 64) - 1
GAMMA = 0x9E3779B97F4A7C15


def _reference(seed: int, count: int) -> list[int]:
    """The first outputs of the splitmix64 generator seeded with ``seed``, as in Vigna's C code
    (state += gamma, then the mixer), in Python integers."""
    out = []
    state = seed
    for _ in range(count):
        state = (state + GAMMA) & MASK
        z = state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK
        out.append(z ^ (z >> 31))
    return out


def _states(seed: int, count: int) -> np.ndarray:
    """The generator's states before each output: seed + k gamma (k = 0, 1, ...)."""
    return np.array([(seed + k * GAMMA) & MASK for k in range(count)], dtype=np.uint64)


def test_the_published_outputs_of_seed_zero():
    first = [0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4, 0x06C45D188009454F, 0xF88BB8A8724C81EC]
    assert _reference(0, 4) == first
    assert splitmix64(_states(0, 4)).tolist() == first


@pytest.mark.parametrize("seed", [0, 1, 0x0123456789ABCDEF, MASK])
def test_the_generator_sequence(seed):
    assert splitmix64(_states(seed, 500)).tolist() == _reference(seed, 500)


def test_shape_scalars_and_the_input_are_kept():
    z = np.arange(12, dtype=np.uint64).reshape(3, 4)
    before = z.copy()
    out = splitmix64(z)
    assert out.shape == (3, 4) and out.dtype == np.uint64
    np.testing.assert_array_equal(z, before)
    assert int(splitmix64(np.uint64(0))) == _reference(0, 1)[0]


def test_other_dtypes_are_refused():
    with pytest.raises(TypeError, match="z must be a uint64"):
        splitmix64(np.arange(4, dtype=np.int64))


def test_consecutive_keys_are_distinct_and_spread():
    out = splitmix64(np.arange(1 << 18, dtype=np.uint64))
    assert len(np.unique(out)) == len(out)
    # The low byte, which a direct-address table indexes by, is uniform: 1024 per value
    # (standard deviation 32).
    counts = np.bincount((out & np.uint64(0xFF)).astype(np.int64), minlength=256)
    assert counts.min() > 850 and counts.max() < 1200


def test_one_flipped_input_bit_flips_each_output_bit_half_the_time():
    rng = np.random.default_rng(7)
    z = rng.integers(0, MASK, size=2000, dtype=np.uint64, endpoint=True)
    bits = np.arange(64, dtype=np.uint64)
    base = splitmix64(z)
    flipped = splitmix64(z[None, :] ^ (np.uint64(1) << bits)[:, None])
    diff = flipped ^ base[None, :]
    # rate[i, o]: share of inputs whose output bit o changes when input bit i flips.
    rate = ((diff[:, :, None] >> bits) & np.uint64(1)).mean(axis=1)
    assert rate.shape == (64, 64)
    # Each estimate has standard deviation 0.011 about 1/2.
    assert 0.42 < rate.min() and rate.max() < 0.58
    assert abs(rate.mean() - 0.5) < 0.005

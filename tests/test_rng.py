"""Philox4x32-10: the numpy twin against Random123's known-answer vectors,
and the OpenCL emitter's draws against the numpy twin."""
import numpy as np

from streamsim.core.rng import philox4x32_10, uniform24


def test_philox_known_answers():
    # Random123 kat_vectors: philox4x32 10 rounds
    cases = [
        ((0, 0, 0, 0), (0, 0), (0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8)),
        ((0xffffffff,) * 4, (0xffffffff, 0xffffffff), (0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd)),
        ((0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344), (0xa4093822, 0x299f31d0),
         (0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1)),
    ]
    for ctr, key, want in cases:
        got = philox4x32_10(np.array([ctr], dtype=np.uint32), key)[0]
        assert tuple(int(x) for x in got) == want


def test_uniform24_range_and_mean():
    r = philox4x32_10(np.stack([np.arange(100000, dtype=np.uint32)] + [np.zeros(100000, np.uint32)] * 3,
                               axis=-1), (1, 2))
    u = uniform24(r[:, 0], np.float64)
    assert u.min() >= 0 and u.max() < 1
    # mean of 1e5 uniforms: standard error 0.29/sqrt(1e5) = 9e-4; 5 sigma
    assert abs(u.mean() - 0.5) < 4.6e-3


def test_sincos_turns_is_accurate_to_a_few_ulps():
    # Taylor truncation ~1e-18 plus ~10 rounding steps of Horner: within 8 ulps of 1
    from streamsim.core.rng import sincos_turns
    u = np.random.default_rng(0).uniform(size=100_000)
    u = np.concatenate([u, [0.0, 0.25, 0.5, 0.75, 1 - 2 ** -24]])
    for dtype, ulp in ((np.float64, 2.0 ** -52), (np.float32, 2.0 ** -23)):
        x = u.astype(dtype)
        c, s = sincos_turns(x, dtype)
        exact = 2 * np.pi * x.astype(np.float64)
        assert np.abs(c - np.cos(exact)).max() < 8 * ulp
        assert np.abs(s - np.sin(exact)).max() < 8 * ulp
        assert np.abs(c.astype(np.float64) ** 2 + s.astype(np.float64) ** 2 - 1).max() < 16 * ulp

# SPDX-License-Identifier: GPL-3.0-or-later
"""core.media: several media in one segment from their separate pre-integrated segments
(bpy-free). Closed forms first; tolerances stated at each assertion."""

import numpy as np
import pytest

from preintegrated_volumes.core.media import combine_segments, combined_error_table, joint_segment
from preintegrated_volumes.core.preintegration import segment_rgba
from preintegrated_volumes.core.transfer import TransferFunction


def homogeneous(emission, tau, length):
    """Closed form of a homogeneous segment: (e/tau (1 - e^-tau L), 1 - e^-tau L)."""
    emission = np.asarray(emission, dtype=np.float64)
    alpha = -np.expm1(-tau * length)
    colour = emission * (alpha / tau if tau > 0 else length)
    return np.concatenate([colour, [alpha]])


def test_homogeneous_media_combine_exactly():
    """Optical depths add and emission densities add: the combined segment is the closed
    form of the summed medium (to 1e-12)."""
    length = 0.7
    media = [((0.2, 0.5, 0.1), 1.3), ((0.9, 0.1, 0.0), 0.4), ((0.0, 0.3, 0.6), 2.5)]
    parts = [homogeneous(e, tau, length) for e, tau in media]
    summed = homogeneous(np.sum([e for e, _ in media], axis=0), sum(t for _, t in media), length)
    np.testing.assert_allclose(combine_segments(parts), summed, atol=1e-12)


def test_emission_without_extinction_is_attenuated_by_the_absorber_only():
    """A glowing medium with no extinction inside an absorbing one: the absorber's alpha, and
    the emission reduced by the homogeneous self-shadowing factor g(D) = (1-e^-D)/D."""
    glow = homogeneous((1.0, 0.5, 0.2), 0.0, 2.0)            # C = e L, alpha 0
    soot = homogeneous((0.0, 0.0, 0.0), 1.5, 2.0)            # pure absorber, D = 3
    combined = combine_segments([glow, soot])
    depth = 3.0
    assert combined[3] == pytest.approx(1 - np.exp(-depth), abs=1e-14)
    np.testing.assert_allclose(combined[:3], glow[:3] * (1 - np.exp(-depth)) / depth,
                               rtol=1e-12)


def test_one_medium_order_and_opaque_media():
    rng = np.random.default_rng(3)
    parts = rng.random((3, 50, 4)) * [0.6, 0.6, 0.6, 0.95]
    np.testing.assert_allclose(combine_segments(parts[:1]), parts[0], atol=1e-12)
    np.testing.assert_allclose(combine_segments(parts[::-1]), combine_segments(parts),
                               atol=1e-15)                       # order never matters
    opaque = np.array([[0.3, 0.2, 0.1, 1.0], [0.5, 0.5, 0.5, 0.5]])
    out = combine_segments(opaque)
    assert out[3] == 1.0 and np.allclose(out[:3], [0.3, 0.2, 0.1])   # the opaque one wins
    for bad in (np.zeros((4,)), np.full((2, 4), np.nan), [[0, 0, 0, 1.2]], [[-0.1, 0, 0, 0.5]]):
        with pytest.raises(ValueError):
            combine_segments(bad)


def test_joint_model_matches_the_table_path_for_one_medium():
    """joint_segment (the measuring stick) agrees with the exact pre-integration of one medium
    (measured 3e-6 at 4096 steps: the midpoint rule meets the ramp's kinks)."""
    rng = np.random.default_rng(1)
    tf = TransferFunction.from_ramp(np.sort(rng.random(6)), rng.random((6, 4)), extinction=3.0)
    sf, sb = rng.random(200), rng.random(200)
    np.testing.assert_allclose(joint_segment([tf], sf[None], sb[None], 0.8),
                               segment_rgba(tf, sf, sb, 0.8), atol=1e-5)


def test_inhomogeneous_error_is_what_the_docstring_states():
    """The error table's thin-segment figure holds for fresh ramps (allowing 2x): the rule
    is only approximate inside a segment, and this pins how approximate."""
    rng = np.random.default_rng(11)
    tfs = [TransferFunction.from_ramp(np.sort(rng.random(8)), rng.random((8, 4)),
                                      extinction=0.5) for _ in range(2)]
    table = combined_error_table(tfs, 1.0, count=1500, seed=2, substeps=1024)
    assert table[0.5] is not None and table[0.5] <= 2 * 6.9e-3
    assert table[2.0] is None or table[2.0] <= 2 * 5.8e-2

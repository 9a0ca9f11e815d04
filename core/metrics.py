# SPDX-License-Identifier: GPL-3.0-or-later
"""Image error metrics for renderer-vs-reference comparisons (docs/design.md §8).

Inputs are premultiplied, scene-linear images ``(H, W, 4)`` RGBA or ``(H, W, 3)`` RGB (the
renderer outputs, row order irrelevant as long as both agree).

- ``rmse``: root mean square over all pixels and the three RGB channels of the
  premultiplied linear RGB. With ``background`` given, both images are first composited
  over it (then it is the RMSE of what a viewer sees). Alpha is not included; compare it
  with ``max_abs(..., channels="alpha")`` or ``rmse(a[..., 3:], b[..., 3:])``.
- ``max_abs``: largest absolute difference over pixels and the chosen channels.
- ``ciede2000_stats``: (mean, 95th percentile) of CIEDE2000 through colour-science:
  composite over ``background`` (default black), clip to [0, 1], treat as linear sRGB
  (no transfer function decoding), -> CIE XYZ -> CIE L*a*b* under D65 (2° observer).
- ``like_figures``: how alike two renders of one scene by different renderers are (the
  extension beside Cycles): coverage overlap (intersection over union of alpha > threshold),
  alpha-centroid distance in pixels, total-opacity ratio and RMSE of the premultiplied RGB
  relative to the reference's peak. These are shape and placement measures, robust to a
  renderer's noise, for scenes whose pixels cannot agree exactly (a different model).
- ``loop_seam``: how well a sequence of frames loops: the RMS difference of its seam (last
  frame to first) beside the median RMS difference of its neighbouring frames.
"""

from __future__ import annotations

import warnings

import numpy as np

__all__ = ["rmse", "max_abs", "ciede2000", "ciede2000_stats", "composite_rgb",
           "coverage_overlap", "alpha_centroid", "like_figures", "loop_seam"]


def composite_rgb(image, background=None) -> np.ndarray:
    """Premultiplied ``image`` -> RGB float64; over ``background`` (RGB) when given.

    An RGB image (3 channels) is taken as opaque and returned unchanged.
    """
    img = np.asarray(image, dtype=np.float64)
    if img.shape[-1] not in (3, 4):
        raise ValueError(f"expected RGB or RGBA in the last axis, got shape {img.shape}")
    rgb = img[..., :3]
    if background is None or img.shape[-1] == 3:
        return rgb
    bg = np.asarray(background, dtype=np.float64)[..., :3]
    return rgb + (1.0 - img[..., 3:4]) * bg


def _check_pair(a, b):
    a = np.asarray(a)
    b = np.asarray(b)
    if a.shape != b.shape:
        raise ValueError(f"shape mismatch: {a.shape} vs {b.shape}")
    return a, b


def rmse(a, b, background=None) -> float:
    """RMSE of linear premultiplied RGB (composited over ``background`` when given)."""
    a, b = _check_pair(a, b)
    diff = composite_rgb(a, background) - composite_rgb(b, background)
    return float(np.sqrt(np.mean(diff * diff)))


def max_abs(a, b, channels: str = "rgba") -> float:
    """Max absolute difference; ``channels``: ``"rgba"`` (all present), ``"rgb"`` or ``"alpha"``."""
    a, b = _check_pair(a, b)
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if channels == "rgb":
        a, b = a[..., :3], b[..., :3]
    elif channels == "alpha":
        if a.shape[-1] != 4:
            raise ValueError("alpha requested from an image without an alpha channel")
        a, b = a[..., 3], b[..., 3]
    elif channels != "rgba":
        raise ValueError("channels must be 'rgba', 'rgb' or 'alpha'")
    return float(np.max(np.abs(a - b))) if a.size else 0.0


def _import_colour():
    # colour-science warns at import about optional SciPy/Matplotlib; they are not needed here.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import colour
    return colour


def linear_srgb_to_lab(rgb) -> np.ndarray:
    """Linear sRGB in [0, 1] -> CIE L*a*b* (D65, L in [0, 100]) via colour-science."""
    colour = _import_colour()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        xyz = colour.RGB_to_XYZ(
            np.asarray(rgb, dtype=np.float64),
            colour.RGB_COLOURSPACES["sRGB"],
            apply_cctf_decoding=False,
        )
        d65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
        return colour.XYZ_to_Lab(xyz, d65)


def ciede2000(a, b, background=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Per-pixel CIEDE2000 between two premultiplied images composited over ``background``."""
    a, b = _check_pair(a, b)
    rgb_a = np.clip(composite_rgb(a, background), 0.0, 1.0)
    rgb_b = np.clip(composite_rgb(b, background), 0.0, 1.0)
    colour = _import_colour()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.asarray(
            colour.delta_E(linear_srgb_to_lab(rgb_a), linear_srgb_to_lab(rgb_b), method="CIE 2000"),
            dtype=np.float64,
        )


def ciede2000_stats(a, b, background=(0.0, 0.0, 0.0)):
    """``(mean, p95)`` of per-pixel CIEDE2000 (see module docstring for the pipeline)."""
    delta = ciede2000(a, b, background=background).ravel()
    return float(np.mean(delta)), float(np.percentile(delta, 95.0))


def coverage_overlap(a, b, threshold=0.05) -> float:
    """Intersection over union of the pixels whose alpha exceeds ``threshold`` (1.0 when
    neither image covers anything)."""
    a, b = _check_pair(a, b)
    covered_a = np.asarray(a)[..., 3] > threshold
    covered_b = np.asarray(b)[..., 3] > threshold
    union = np.count_nonzero(covered_a | covered_b)
    return 1.0 if union == 0 else np.count_nonzero(covered_a & covered_b) / union


def alpha_centroid(image) -> np.ndarray:
    """Alpha-weighted centroid ``(row, column)`` in pixels; NaN for an empty image."""
    alpha = np.asarray(image, dtype=np.float64)[..., 3]
    total = alpha.sum()
    if not total > 0.0:
        return np.array([np.nan, np.nan])
    rows, cols = np.indices(alpha.shape)
    return np.array([(rows * alpha).sum() / total, (cols * alpha).sum() / total])


def like_figures(image, reference, threshold=0.05) -> dict:
    """Shape and placement of ``image`` against ``reference`` (see the module docstring):
    ``overlap``, ``centroid_px``, ``opacity_ratio`` (total alpha over the reference's) and
    ``relative_rmse`` (RGB RMSE over the reference's peak RGB)."""
    image, reference = _check_pair(image, reference)
    image = np.asarray(image, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    ref_alpha = reference[..., 3].sum()
    peak = float(reference[..., :3].max()) if reference.size else 0.0
    return {
        "overlap": coverage_overlap(image, reference, threshold),
        "centroid_px": float(np.linalg.norm(alpha_centroid(image) - alpha_centroid(reference))),
        "opacity_ratio": float(image[..., 3].sum() / ref_alpha) if ref_alpha > 0 else float("nan"),
        "relative_rmse": rmse(image, reference) / peak if peak > 0 else float("nan"),
    }


def loop_seam(frames):
    """(seam, median step) of a sequence played in a loop: the RMS difference between the
    last frame and the first, and the median of the RMS differences between neighbouring
    frames (any arrays of one shape: grids or images). A seamless loop's seam is no larger
    than a typical step."""
    frames = [np.asarray(f, dtype=np.float64) for f in frames]
    if len(frames) < 3:
        raise ValueError(f"a loop needs at least 3 frames, got {len(frames)}")

    def step(a, b):
        return float(np.sqrt(np.mean((a - b) ** 2)))
    steps = [step(a, b) for a, b in zip(frames, frames[1:])]
    return step(frames[-1], frames[0]), float(np.median(steps))

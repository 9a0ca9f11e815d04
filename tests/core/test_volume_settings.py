# SPDX-License-Identifier: GPL-3.0-or-later
"""core.volume_settings: the frozen drawing settings (bpy-free)."""

import dataclasses

import numpy as np
import pytest

from preintegrated_volumes.core.shading import Isosurface, Lighting
from preintegrated_volumes.core.volume_settings import VolumeSettings


def test_defaults_are_the_panels_defaults_and_frozen():
    settings = VolumeSettings()
    assert (settings.technique, settings.classification, settings.mode,
            settings.ray_samples, settings.table_size) == (
        "RAYCAST", "PRE_INTEGRATED", "DVR", "VOXEL_PLANES", None)
    with pytest.raises(dataclasses.FrozenInstanceError):
        settings.technique = "VIEW_SLABS"


@pytest.mark.parametrize("field, value", [("technique", "SLABS"), ("mode", "dvr"),
                                          ("classification", "PRE"), ("table_size", 100),
                                          ("sampling_rate", 0.0), ("sampling_rate", float("nan")),
                                          ("table_method", "FAST"), ("ray_samples", "X")])
def test_bad_values_are_refused_with_the_field_named(field, value):
    with pytest.raises(ValueError, match=field):
        VolumeSettings(**{field: value})


def test_split_and_length_rule():
    split = VolumeSettings()                             # on by default
    assert split.splits and split.length_rule == "nearest"
    assert not VolumeSettings(split_segments=False).splits
    for other in (dict(ray_samples="RAY"), dict(technique="VIEW_SLABS"),
                  dict(classification="POST_CLASSIFIED")):
        assert not VolumeSettings(split_segments=True, **other).splits
        assert VolumeSettings(split_segments=True, **other).length_rule == "ratio"


def test_drawn_mode_without_surfaces():
    surface = (Isosurface(0.5),)
    assert VolumeSettings(mode="MIXED").drawn_mode == "DVR"
    assert VolumeSettings(mode="ISOSURFACES").drawn_mode is None
    assert VolumeSettings(mode="MIXED", isosurfaces=surface).drawn_mode == "MIXED"
    assert VolumeSettings(mode="ISOSURFACES", isosurfaces=surface, shading=True).shaded is False
    assert VolumeSettings(shading=True).shaded

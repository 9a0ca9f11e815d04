# SPDX-License-Identifier: GPL-3.0-or-later
"""Fixtures of the Blender tests."""

import pytest


@pytest.fixture
def user_presets(tmp_path, monkeypatch):
    """User presets in a folder of this test (never the machine's own)."""
    from preintegrated_volumes.blender import presets
    folder = tmp_path / "user_presets"
    folder.mkdir()
    monkeypatch.setattr(presets, "user_directory", lambda _package, create=False: folder)
    return folder

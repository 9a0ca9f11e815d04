# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared fixtures. Tests run inside the ``bpy`` module (Blender as a Python module) in
background mode; GPU tests get their context through a render engine (see gpu_harness).

Layout by layer: ``tests/core`` (numpy alone), ``tests/blender`` (bpy, Blender data, the
front), ``tests/gpu`` (renders). Every test imports the add-on's code as one package,
``preintegrated_volumes`` (the repository root is not on ``sys.path``, so there is no second
``core``): with bpy it is the add-on itself; without bpy a bare package of the same folders,
so the core tests still run with numpy alone.
"""

import sys
import types

import pytest

from addon_loader import PACKAGE, REPO_ROOT, load_addon

try:
    import bpy
except ImportError:  # bpy-free runs (plain numpy) still collect the core tests
    bpy = None

if PACKAGE not in sys.modules:
    if bpy is not None:
        load_addon()
    else:
        package = types.ModuleType(PACKAGE)
        package.__path__ = [str(REPO_ROOT)]
        sys.modules[PACKAGE] = package


@pytest.fixture
def empty_blend():
    """A fresh, empty Blender session state for each test."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield
    bpy.ops.wm.read_factory_settings(use_empty=True)


@pytest.fixture
def addon(empty_blend):
    """The add-on registered for one test and unregistered after it."""
    module = load_addon()
    module.register()
    try:
        yield module
    finally:
        module.unregister()


@pytest.fixture
def gpu_run():
    """``gpu_run(fn)`` calls ``fn`` with a live GPU context and returns its result."""
    from gpu_harness import run_with_gpu
    return run_with_gpu


@pytest.fixture(scope="session")
def built_extension(tmp_path_factory):
    """The extension zip, built and validated once per test session."""
    from extension_tools import build_extension
    return build_extension(tmp_path_factory.mktemp("dist"))

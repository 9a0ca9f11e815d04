"""Shared fixtures. Tests run inside the ``bpy`` module (Blender as a Python module) in
background mode; GPU tests get their context through a render engine (see gpu_harness)."""

import pytest

try:
    import bpy
except ImportError:  # bpy-free runs (plain numpy) still collect the core tests
    bpy = None


@pytest.fixture
def empty_blend():
    """A fresh, empty Blender session state for each test."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    yield
    bpy.ops.wm.read_factory_settings(use_empty=True)


@pytest.fixture
def addon(empty_blend):
    """The add-on registered for one test and unregistered after it."""
    from addon_loader import load_addon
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

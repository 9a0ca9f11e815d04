# SPDX-License-Identifier: GPL-3.0-or-later
"""The layer rule of docs/design.md §1, read from the source (no bpy needed): core ←
Blender data ← GPU renderer ← front; nothing imports a higher layer, ``core`` imports no
Blender module and ``api.py`` does not import the renderer."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LAYERS = {"core": 0, "blender": 1, "properties": 1, "renderer": 2, "gpu_shaders": 2,
          "operators": 3, "ui": 3, "api": 3}
BLENDER_MODULES = {"bpy", "gpu", "gpu_extras", "mathutils", "bmesh", "blf", "bl_math",
                   "openvdb", "OpenImageIO", "bpy_extras", "idprop", "aud", "freestyle"}


def top_package(path):
    """The first component below the repository root, e.g. 'core' or 'api'."""
    parts = path.relative_to(ROOT).with_suffix("").parts
    return parts[0]


def sources():
    for folder in ("core", "blender", "renderer", "gpu_shaders", "operators", "ui"):
        yield from sorted((ROOT / folder).rglob("*.py"))
    yield ROOT / "api.py"
    yield ROOT / "properties.py"


def imported(path):
    """(top package of the add-on or None, absolute module name or None) per import."""
    tree = ast.parse(path.read_text(), str(path))
    package = path.relative_to(ROOT).parent.parts   # () for files in the root
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield None, alias.name.split(".")[0], node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                yield None, (node.module or "").split(".")[0], node.lineno
                continue
            base = package[:len(package) - (node.level - 1)] if node.level > 1 else package
            if node.level - 1 > len(package):
                raise AssertionError(f"{path}: import above the add-on root")
            target = list(base) + (node.module.split(".") if node.module else [])
            if target:
                yield target[0], None, node.lineno
            else:   # "from .. import a, b" at the root: each name is a top package
                for alias in node.names:
                    yield alias.name, None, node.lineno


@pytest.mark.parametrize("path", list(sources()), ids=lambda p: str(p.relative_to(ROOT)))
def test_no_module_imports_a_higher_layer(path):
    own = top_package(path)
    for target, absolute, line in imported(path):
        if target is not None:
            assert target in LAYERS, f"{path.name}:{line} imports unknown package {target}"
            assert LAYERS[target] <= LAYERS[own], (
                f"{path.relative_to(ROOT)}:{line} ({own}) imports {target}, a higher layer")
            if own == "api":
                assert target != "renderer", f"api.py:{line} imports the renderer"
        if own == "core" and absolute is not None:
            assert absolute not in BLENDER_MODULES, (
                f"{path.relative_to(ROOT)}:{line} imports {absolute}: core is bpy-free")


def test_one_copy_of_core_in_a_test_session():
    """Tests import the add-on's code only as ``preintegrated_volumes``: a top-level
    ``core`` would be a second copy whose classes fail isinstance checks against the first."""
    import sys
    import preintegrated_volumes.core.transfer  # noqa: F401
    assert not [name for name in sys.modules if name == "core" or name.startswith("core.")]


@pytest.mark.slow
def test_core_tests_run_with_numpy_alone(tmp_path):
    """``tests/core`` with ``import bpy`` failing: no core test needs Blender."""
    import subprocess
    import sys
    (tmp_path / "bpy.py").write_text("raise ImportError('blocked: core tests need no bpy')\n")
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "not slow",
         str(ROOT / "tests" / "core")], cwd=ROOT, capture_output=True, text=True,
        env={**__import__("os").environ, "PYTHONPATH": str(tmp_path)}, timeout=600)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    assert " passed" in result.stdout and "skipped" not in result.stdout.splitlines()[-1]


def test_every_source_file_says_its_licence():
    missing = [str(path.relative_to(ROOT)) for folder in ("core", "blender", "renderer",
                                                          "gpu_shaders", "operators", "ui",
                                                          "bench", "tools", "tests")
               for path in sorted((ROOT / folder).rglob("*"))
               if path.suffix in (".py", ".glsl") and "__pycache__" not in path.parts
               and "SPDX-License-Identifier: GPL-3.0-or-later" not in path.read_text()[:300]]
    assert not missing, missing

# SPDX-License-Identifier: GPL-3.0-or-later
"""Build the extension zip with Blender's own tool, and run scripts in a fresh Blender
(bpy) process whose user resources are a temporary directory."""

import os
import subprocess
import sys
from pathlib import Path

import bpy

from addon_loader import REPO_ROOT

EXT_TOOL = Path(bpy.utils.system_resource("SCRIPTS")) / "addons_core/bl_pkg/cli/blender_ext.py"


# Prepended to a fresh process's script: the shared scene helpers (tools/render_helpers.py).
RENDER_HELPERS = (f"import sys; sys.path.insert(0, {str(REPO_ROOT / 'tools')!r}); "
                  "import render_helpers as rh\n")


def build_extension(output_dir):
    """Fetch the manifest's wheels, validate, build; returns the zip (also validated)."""
    python = sys.executable
    subprocess.run([python, str(REPO_ROOT / "tools/fetch_wheels.py")], check=True)
    subprocess.run([python, str(EXT_TOOL), "validate", str(REPO_ROOT)], check=True)
    subprocess.run([python, str(EXT_TOOL), "build", "--split-platforms", "--source-dir",
                    str(REPO_ROOT), "--output-dir", str(output_dir)], check=True,
                   capture_output=True)
    archives = sorted(Path(output_dir).glob("preintegrated_volumes-*.zip"))
    for archive in archives:
        subprocess.run([python, str(EXT_TOOL), "validate", str(archive)], check=True)
    (archive,) = [a for a in archives if "linux_x64" in a.name]   # this machine's
    return archive


def run_blender_python(script, user_resources, timeout=300):
    """Run ``script`` in a new bpy process with BLENDER_USER_RESOURCES=user_resources."""
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user_resources))
    done = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return done

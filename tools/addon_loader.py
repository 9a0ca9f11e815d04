# SPDX-License-Identifier: GPL-3.0-or-later
"""Import the repository root as the add-on package ``preintegrated_volumes``.

The checkout folder can have any name (CI clones into ``x``), so the package is loaded from
its path. Relative imports inside the add-on then resolve as they do in Blender.
"""

import importlib.util
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]  # tools/ sits in the repository root
PACKAGE = "preintegrated_volumes"


def load_addon():
    module = sys.modules.get(PACKAGE)
    if module is not None:
        return module
    spec = importlib.util.spec_from_file_location(
        PACKAGE, REPO_ROOT / "__init__.py", submodule_search_locations=[str(REPO_ROOT)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = module
    spec.loader.exec_module(module)
    return module

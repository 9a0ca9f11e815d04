# SPDX-License-Identifier: GPL-3.0-or-later
"""bpy-free numpy core of Pre-Integrated Volumes.

Nothing in this package may import ``bpy`` or ``gpu``: it carries the math (transfer
functions, pre-integration tables, the CPU reference renderer, EXR I/O) and is tested with
plain numpy. Modules import each other relatively so the package works both as the
top-level ``core`` (tests, benchmarks) and inside the installed extension.
"""

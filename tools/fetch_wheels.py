# SPDX-License-Identifier: GPL-3.0-or-later
"""Download the wheels that blender_manifest.toml lists into ./wheels (git-ignored).

Each wheel file name says which distribution, version, Python tag, ABI and platform it is, so
`pip download` is asked for exactly that file; a wheel already present is kept.
"""

import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def wheel_request(filename):
    stem = filename.removesuffix(".whl")
    name, version, python_tag, abi_tag, platform_tag = stem.split("-")
    args = [f"{name}=={version}", "--no-deps", "--only-binary=:all:"]
    if platform_tag != "any":
        args += ["--platform", platform_tag, "--python-version", python_tag.removeprefix("cp"),
                 "--implementation", "cp", "--abi", abi_tag]
    return args


def main():
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text(encoding="utf-8"))
    target = ROOT / "wheels"
    target.mkdir(exist_ok=True)
    for entry in manifest.get("wheels", []):
        path = (ROOT / entry).resolve()
        if path.exists():
            continue
        print(f"fetching {path.name}")
        subprocess.run([sys.executable, "-m", "pip", "download", "-q", "-d", str(target),
                        *wheel_request(path.name)], check=True)
        if not path.exists():
            sys.exit(f"pip did not produce {path.name}; fix the name in blender_manifest.toml")


if __name__ == "__main__":
    main()

#!/usr/bin/env bash
# Creates .venv with a working Python 3.13 and the pinned packages, and makes sure Mesa's EGL
# libraries are present (they give the bpy module an OpenGL context without a GPU).
# Safe to run repeatedly: a venv whose requirements stamp matches is reused untouched.
set -euo pipefail
cd "$(dirname "$0")/.."

pick_python() {
    local candidates=()
    if command -v pyenv >/dev/null 2>&1; then
        local root; root=$(pyenv root 2>/dev/null || true)
        if [ -n "$root" ]; then
            for p in "$root"/versions/3.13.*/bin/python3.13; do [ -x "$p" ] && candidates+=("$p"); done
        fi
    fi
    for p in "$HOME"/.pyenv/versions/3.13.*/bin/python3.13 /usr/local/bin/python3.13 /usr/bin/python3.13 python3.13; do
        candidates+=("$p")
    done
    for p in "${candidates[@]}"; do
        # The pyenv shim exists but fails unless 3.13 is selected: only accept one that really runs.
        if "$p" -c 'import sys; assert sys.version_info[:2] == (3, 13)' >/dev/null 2>&1; then
            echo "$p"; return 0
        fi
    done
    return 1
}

ensure_egl() {
    local missing=()
    for pkg in libegl1 libegl-mesa0 libgl1-mesa-dri; do
        dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
    done
    [ ${#missing[@]} -eq 0 ] && return 0
    command -v apt-get >/dev/null 2>&1 || { echo "warning: missing ${missing[*]} and no apt-get; GPU tests may fail" >&2; return 0; }
    local sudo=""; [ "$(id -u)" -ne 0 ] && sudo="sudo"
    echo "Installing Mesa EGL packages: ${missing[*]}"
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}"
}

ensure_egl

stamp=.venv/.requirements-stamp
want=$(sha256sum requirements-dev.txt | cut -d' ' -f1)
if [ -x .venv/bin/python ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] \
   && .venv/bin/python -c 'import sys; assert sys.version_info[:2] == (3, 13)' >/dev/null 2>&1; then
    exit 0
fi

py=$(pick_python) || {
    echo "error: no working Python 3.13 found. Install one (e.g. 'pyenv install 3.13') and retry." >&2
    exit 1
}
echo "Creating .venv with $py"
rm -rf .venv
"$py" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -r requirements-dev.txt
echo "$want" > "$stamp"

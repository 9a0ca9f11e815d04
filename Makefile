# Every target bootstraps .venv first (Python 3.13, pinned packages, Mesa EGL); reruns are fast.
PY := .venv/bin/python
EXT_TOOL = $$(ls .venv/lib/python3.13/site-packages/bpy/*/scripts/addons_core/bl_pkg/cli/blender_ext.py | head -n 1)

.PHONY: setup demo test test-fast bench thumbnails build validate clean

setup:
	@bash tools/bootstrap.sh

demo: setup
	$(PY) tools/demo.py --output out/demo.png

test: setup
	$(PY) -m pytest

test-fast: setup
	$(PY) -m pytest -m "not slow"

bench: setup
	$(PY) bench/run_all.py

thumbnails: setup
	$(PY) tools/preset_thumbnails.py

build: setup
	$(PY) tools/fetch_wheels.py
	mkdir -p dist
	$(PY) $(EXT_TOOL) build --split-platforms --source-dir . --output-dir dist

validate: setup
	$(PY) $(EXT_TOOL) validate .

clean:
	rm -rf out dist .pytest_cache

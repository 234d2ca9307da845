# One-command set-up and test entry points. See README.md.
PY ?= python3.11
VENV ?= .venv
BIN := $(VENV)/bin
TORCH_PIN := torch==2.13.0
EXTRAS ?= train,usd,ray,bag,dev

.PHONY: setup setup-blender system venv test test-slow test-blender test-all lint demo bench clean

setup: system venv

# System pieces: libLLVM >= 16 for Mitsuba's llvm_ad_rgb variant (falls back to scalar_rgb without it).
system:
	@if ! ls /usr/lib/x86_64-linux-gnu/libLLVM-19.so* >/dev/null 2>&1 && ! ls /usr/lib/*/libLLVM.so.19* >/dev/null 2>&1; then \
	  if command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	    (apt-get update -qq && apt-get install -y -qq libllvm19) || echo "warning: could not install libllvm19; Mitsuba will fall back to scalar_rgb"; \
	  else echo "warning: install libLLVM >= 16 (Debian: libllvm19) for Mitsuba's fast variant"; fi; \
	fi

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# The CPU torch is installed first so that no CUDA build is pulled by the train extra.
venv: $(BIN)/python
	$(BIN)/pip install -q $(TORCH_PIN)
	$(BIN)/pip install -q -e ".[$(EXTRAS)]"

test: setup
	$(BIN)/python -m pytest -q -m "not slow"

# The slow tests alone (whole jobs, the 60-scene no-loss render, long benches' smoke runs); CI runs them.
test-slow: setup
	$(BIN)/python -m pytest -q -m slow

# ruff (configured in pyproject.toml): lint and the format check over the whole tree.
lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# The optional Blender backend: bpy (about 820 MB installed; Python 3.11) into the same venv.
# It pins numpy < 2 and OpenCV 4.11 (see pyproject's blender extra).
# BLENDER_OPTIONAL=1 (CI): where the wheel cannot be had, say so loudly and go on; the Blender
# tests then skip with that reason in the summary.
setup-blender: setup
	@$(BIN)/pip install -q -e ".[$(EXTRAS),blender]" || { \
	  if [ "$(BLENDER_OPTIONAL)" = 1 ]; then \
	    echo "WARNING: could not install the blender extra (bpy); the Blender backend tests will be SKIPPED"; \
	  else exit 1; fi; }

# The whole default suite in the Blender environment (numpy < 2, OpenCV 4.11 beside bpy), the
# Blender backend's tests and its parity with Mitsuba included (CI runs it after make test), so
# no code path depends on an API one supported numpy or OpenCV lacks.
test-blender: setup-blender
	$(BIN)/python -m pytest -q -rs -m "not slow"

test-all: setup
	$(BIN)/python -m pytest -q

demo: setup
	$(BIN)/hiss-gen render --scenes 2 --out data/demo

bench: setup
	$(BIN)/python bench/scene_bench.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache

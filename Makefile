# The two commands the README gives: `make run` and `make test`.
# Both create the virtual environment on first use; nothing needs installing by hand.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test test-lowest lint venv clean clean-cache figures bench

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# torch 2.13.0 first: a CPU build that pip finds on this machine's disk; the `rl` extra
	# (Stable-Baselines3) then installs nothing more of torch
	$(BIN)/python -m pip install --quiet "torch==2.13.0"
	$(BIN)/python -m pip install --quiet -e ".[test,rl,sweep,dev]"
	# compile every numba kernel into the cache once (a few minutes), so that a first
	# gym.make or reproduce loads compiled code (docs/performance.md, "Cold start")
	$(BIN)/softtwin warmup --quiet
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(BIN)/softtwin reproduce --out out
	@echo "figures (PNG) and summary.json are in out/"

# Regenerate the figures shown in the README.
figures: $(STAMP)
	$(BIN)/softtwin reproduce --out docs/figures --quiet --tiers
	$(BIN)/softtwin sweep examples/sweeps/grasp_stiffness_speed.toml --out docs/figures/sweep_grasp.parquet --workers 2 --quiet
	$(BIN)/softtwin sweep-plot docs/figures/sweep_grasp.parquet --x speed --x2 fingers.0.wn --y success_rate --out docs/figures/sweep_grasp.png
	rm -f docs/figures/sweep_grasp.parquet

# The style check runs first: ruff (pinned in the `dev` extra) formats and lints every Python file.
lint: $(STAMP)
	$(BIN)/ruff format --check src tests benchmarks examples
	$(BIN)/ruff check src tests benchmarks examples

test: lint
	$(BIN)/python -m pytest

# The environments on the lowest Gymnasium that pyproject.toml admits (1.1 brought the
# autoreset modes the native vector env needs), in a venv of their own; CI runs it after `test`.
LOWEST ?= .venv-lowest
test-lowest:
	$(PYTHON) -m venv $(LOWEST)
	$(LOWEST)/bin/python -m pip install --quiet --upgrade pip
	$(LOWEST)/bin/python -m pip install --quiet "gymnasium==1.1.1" -e ".[test]"
	$(LOWEST)/bin/python -m pytest -m "not slow" tests/envs tests/test_policies.py

# The benchmark suite (a few minutes); ratios against baselines measured in the same run.
bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

clean: clean-cache
	rm -rf $(VENV) .pytest_cache

# numba's compiled-function cache (rebuilt on next use); clear it after editing the engine:
# numba does not notice a change in a function compiled into another file's (docs/performance.md)
clean-cache:
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete

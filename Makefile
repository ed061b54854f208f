# Two commands for a fresh machine:  make demo  (train Survive on CartPole-v1 and evaluate it)
#                                    make test  (lint, type-check and run the test suite)
VENV ?= .venv
# PyTorch first, so that nothing pulls in another build. On this project's machines torch==2.13.0 is a CPU
# build on disk; elsewhere pass pip options too, e.g. TORCH="torch==2.13.0 --index-url <a CPU-only wheel index>"
TORCH ?= torch==2.13.0
BIN := $(VENV)/bin

.PHONY: demo test test-slow install mutate

install: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet $(TORCH)
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $@

demo: install
	$(BIN)/survive train --env CartPole-v1 --steps 3000 --seed 0 --out runs/cartpole --overwrite
	$(BIN)/survive eval runs/cartpole --episodes 20

test: install
	$(BIN)/ruff check survive tests benchmarks tools
	$(BIN)/ruff format --check survive tests benchmarks tools
	$(BIN)/mypy survive
	$(BIN)/python -m pytest -q -n 2 -m "not slow"

# The tests marked slow (tens of seconds each; not in CI): a two-node Ray cluster on 127.0.0.1
test-slow: install
	$(BIN)/python -m pytest -q -m slow

# Mutation testing of the core modules (not in CI: minutes to an hour per module here; resumable).
# make mutate MODULES=labels,compare.stats
MODULES ?= labels,buffers,evaluation,planning.scores,planning.rule,planning.samplers,planning.cem,planning.planners,callbacks,serialization,agent,compare.stats,compare.report,compare.summary,compare.results,compare.runs,shield,models.world,policy,episodes,state_dicts
mutate: install
	$(BIN)/python -m pip install --quiet -e ".[mutation]"
	$(BIN)/python tools/mutation.py --modules $(MODULES)

# Two set-up commands: `make train` and `make test`. Both create or update .venv first.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.pccl-installed
PACKAGES := src/pccl_msgs_py src/pccl_sim_bridge src/pccl_curriculum src/pccl_agent
ARGS ?=

.PHONY: chromium venv train train-paper test lint bench experiments report fig1 clean-venv

venv: $(STAMP)

$(STAMP): requirements.txt requirements-dev.txt $(foreach p,$(PACKAGES),$(p)/setup.py)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip>=24"
	$(PY) -m pip install --quiet -r requirements.txt -r requirements-dev.txt
	$(PY) -m pip install --quiet --no-deps $(foreach p,$(PACKAGES),-e $(p))
	touch $@

## The viewer's browser test drives Debian's headless chromium (Playwright's own download
## cannot be fetched): install it where missing (as root).
chromium:
	command -v chromium >/dev/null || { apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium; }

## Train the best measured recipe (train --preset any-pose: every tool pose, ten arms in
## process) on the embedded simulator (pass flags with ARGS="...").
train: $(STAMP)
	$(PY) -m pccl_agent.apps.train $(ARGS)

## Train the paper's own recipe (Table I, e_m 0.05, 3000 epochs: train --preset paper).
train-paper: $(STAMP)
	$(PY) -m pccl_agent.apps.train --preset paper $(ARGS)

## Run the whole test suite (unit, ROS graph over real DDS, end-to-end smoke).
test: $(STAMP) chromium
	$(PY) -m ruff check .
	$(PY) -m pytest $(ARGS)

lint: $(STAMP)
	$(PY) -m ruff check .

## Speed benchmarks (not tests); figures go to docs/benchmarks.md.
bench: $(STAMP)
	$(PY) benchmarks/bench_sim.py
	$(PY) benchmarks/bench_ros_lockstep.py
	$(PY) benchmarks/bench_train.py

## The paper's grid (reward x method x 10 seeds, 3000 epochs; resumable) and the report in
## docs/results/. `make experiments ARGS=--quick` is a ~10 minute first look.
experiments: $(STAMP)
	$(PY) -m pccl_agent.research.experiments $(ARGS)

## Rebuild docs/results/ from the run folders under runs/experiments and the records in docs/results/runs.
report: $(STAMP)
	$(PY) -m pccl_agent.research.report $(ARGS)

## Fig. 1: renders of a trained policy reaching a goal. Without ARGS, the report's two
## figures from the committed run records; ARGS="--checkpoint RUN_DIR --out F.png" for others.
FIG1_PAPER := docs/results/runs/paper/dense-pccl-s0
FIG1_PRECISE := docs/results/runs/paper-precise-v2-1500ep/dense-pccl-s0
fig1: $(STAMP)
ifeq ($(strip $(ARGS)),)
	$(PY) -m pccl_agent.apps.render --checkpoint $(FIG1_PAPER) --out docs/results/fig1.png --min-steps 6
	$(PY) -m pccl_agent.apps.render --checkpoint $(FIG1_PRECISE) --out docs/results/fig1-precise.png --min-steps 8
else
	$(PY) -m pccl_agent.apps.render $(ARGS)
endif

clean-venv:
	rm -rf $(VENV)

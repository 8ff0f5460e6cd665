# puma_osc: `make demo` runs the paper's experiment, `make test` runs the tests.
# Each target does its own set-up: a .venv with the pinned packages and this package.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
DEPS := $(VENV)/.deps-installed
# DDS stays on this machine: loopback discovery and a domain id of our own.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_DOMAIN_ID ?= 42
# the targets below that write results/ rewrite committed files, and say so first
REWRITES = @echo "$@: rewrites the committed results in $(1) (git diff --stat $(1) shows what changed)"

.PHONY: all install test test-quick demo demo-lockstep demo-spatial demo-switch demo-rates \
	demo-starvation \
	demo-two-hosts demo-obstacle demo-payload robustness bench lint clean

all: test

$(DEPS): requirements.in requirements.lock
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -r requirements.in -c requirements.lock
	touch $(DEPS)

install: $(DEPS)
	$(PY) -m pip install --quiet --no-deps --no-build-isolation --force-reinstall .

# every tier, the colcon install space included (test/test_install_space.py)
test: install
	$(PY) -m pytest -q test

# the pure tier only (no DDS, no node; tiers in pyproject.toml and test/conftest.py)
test-quick: install
	$(PY) -m pytest -q -m pure test

demo: install
	$(call REWRITES,results/paper/)
	$(VENV)/bin/bringup --experiment paper --mode realtime --out results/paper

demo-lockstep: install
	$(call REWRITES,results/paper-lockstep/)
	$(VENV)/bin/bringup --experiment paper --mode lockstep --out results/paper-lockstep

# the 6-DOF experiment (config/experiments/spatial.yaml), sliding and velocity PD, lockstep
demo-spatial: install
	$(call REWRITES,results/spatial/)
	$(VENV)/bin/bringup --experiment spatial --mode lockstep --out results/spatial

demo-rates: install
	$(call REWRITES,results/rates/)
	$(PY) -m puma_osc.studies.rates --out results/rates

# the servo under delay: the spatial and paper moves at 100 to 1000 Hz with 0, 1 and 2 busy
# loops beside the graph (five runs each, real time), and delays injected in lockstep
demo-starvation: install
	$(call REWRITES,results/starvation/)
	$(PY) -m puma_osc.studies.starvation --out results/starvation

demo-switch: install
	$(call REWRITES,results/switch/)
	$(PY) -m puma_osc.studies.switch --realtime --out results/switch

# ESPRIT and DAPROC on emulated hosts (network namespaces, root): the paper experiment in three
# layouts and both modes, cut links, a capture of the machine's interfaces (results/two-hosts/)
demo-two-hosts: install
	$(call REWRITES,results/two-hosts/)
	$(PY) -m puma_osc.studies.two_hosts.run --out results/two-hosts

# obstacle avoidance: four experiments x (sliding, velocity PD lockstep; sliding real
# time), metrics from the sim's ground-truth clearance, figures, the stall study
demo-obstacle: install
	$(call REWRITES,results/obstacle/)
	$(PY) -m puma_osc.studies.obstacles.demo --out results/obstacle

# the pick-up: the paper move, 2 kg attached at the bottom, up and down again; adaptation off
# and on (lockstep), on with measurement noise (lockstep), on in real time
demo-payload: install
	$(call REWRITES,results/payload/)
	$(PY) -m puma_osc.studies.payload run --out results/payload

robustness: install
	$(call REWRITES,results/robustness/)
	$(PY) -m puma_osc.studies.robustness.run --out results/robustness

bench: install
	$(PY) -m puma_osc.bench.model
	$(PY) -m puma_osc.bench.sim
	$(PY) -m puma_osc.bench.control
	$(PY) -m puma_osc.bench.graph
	$(PY) -m puma_osc.bench.loop
	$(PY) -m puma_osc.bench.obstacles
	$(PY) -m puma_osc.bench.estimator
	$(PY) -m puma_osc.bench.restart

lint: $(DEPS)
	$(VENV)/bin/ruff check puma_osc sim_bridge test

clean:
	rm -rf $(VENV) build install log *.egg-info

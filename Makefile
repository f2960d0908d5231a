# Every target that needs the virtual environment creates it when missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-dev
BENCH_STAMP := $(VENV)/.installed-bench

.PHONY: setup test test-slow lint train-skills train-maze train-baselines collect-manip train-manip-critics train-manip bench-maze bench-skills bench-manip bench-manip-skills manip-skills manip-gif clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

$(BENCH_STAMP): $(STAMP)
	$(BIN)/python -m pip install -q -e '.[dev,bench]' || echo "peers (navix, xminigrid) not installable; bench runs without them"
	touch $(BENCH_STAMP)

setup: $(STAMP)

test: $(STAMP)
	JAX_PLATFORMS=cpu $(BIN)/python -m pytest -q -n 2 --dist loadgroup --durations=15

test-slow: $(STAMP)
	JAX_PLATFORMS=cpu $(BIN)/python -m pytest -q -m slow

lint: $(STAMP)
	$(BIN)/ruff check vfs_jax envs experiments tests

# Learned GoTo skills (A2C) and critics of all 13 maze skills: cpu preset on a CPU host, full on a GPU
train-skills: $(STAMP)
	$(BIN)/python -m experiments.train_skills $(if $(PRESET),--preset $(PRESET),)

# VFS + DDQN on the maze tasks over the learned critics and GoTo skills (trained first when runs/skills/<preset> has
# none): the cpu preset on a CPU host, full on a GPU (PRESET=smoke|cpu|full overrides; JOBS=N runs the tasks as N
# concurrent processes, for a GPU)
train-maze: $(STAMP)
	$(BIN)/python -m experiments.train_maze $(if $(PRESET),--preset $(PRESET),) $(if $(REPR),--repr $(REPR),) $(if $(JOBS),--jobs $(JOBS),)
	$(if $(BASELINES),$(MAKE) train-baselines,)

# Representation baselines (issue 17): the same DDQN and skills over AE, CPC (offline encoders, trained
# first by experiments.train_repr) and Raw, VAE, CURL (trained with the DDQN), the appendix's VFS + X
# combinations and its embedding-size ablation (2x, 5x); tables under results/maze/<repr>, all of them beside
# the paper's in results/maze/summary.md. `make train-maze BASELINES=1` runs this too.
BASELINE_REPRS := ae cpc raw vae curl vfs+raw vfs+ae vfs+vae vfs+cpc
train-baselines: $(STAMP)
	for r in $(BASELINE_REPRS); do $(BIN)/python -m experiments.train_maze --repr $$r $(if $(PRESET),--preset $(PRESET),) || exit 1; done
	for r in ae vae curl; do for d in 26 65; do $(BIN)/python -m experiments.train_maze --repr $$r --repr-dim $$d $(if $(PRESET),--preset $(PRESET),) || exit 1; done; done
	$(BIN)/python -m experiments.maze_summary

# Table-top skill-transition shards (C MuJoCo on a CPU host, MJX on a GPU) and the critics from the camera
collect-manip: $(STAMP)
	$(BIN)/python -m experiments.collect_manip $(if $(PRESET),--preset $(PRESET),)

train-manip-critics: $(STAMP)
	$(BIN)/python -m experiments.train_manip_critics $(if $(PRESET),--preset $(PRESET),)

# VFS-MB end to end (data, critics, one-step models, MPC, Table 3): cpu preset on a CPU host, full on a GPU
train-manip: $(STAMP)
	$(BIN)/python -m experiments.train_manip $(if $(PRESET),--preset $(PRESET),)

bench-skills: $(STAMP)
	$(BIN)/python -m experiments.bench_skills --envs MultiRoom-N6,KeyCorridor-S6R3 --batches 1,1024,16384 --modes while,scan --json docs/bench_skills_cpu.json

bench-maze: $(BENCH_STAMP)
	$(BIN)/python -m experiments.bench_maze --json docs/bench_maze_cpu.json

bench-manip: $(STAMP)
	$(BIN)/python -m experiments.bench_manip --batches 1024,8192 --skill-batches 1024 --control-steps 1 --json docs/bench_manip_cpu.json

bench-manip-skills: $(STAMP)
	$(BIN)/python -m experiments.bench_manip_skills --task Tabletop-O10 --batch 64 --mjx-batch 32 --json docs/bench_manip_skills_cpu.json

manip-skills: $(STAMP)
	$(BIN)/python -m experiments.manip_skills --episodes 1000 --batch 250 --json docs/manip_skills_cpu.json

manip-gif: $(STAMP)
	$(BIN)/python -m experiments.gif_manip --task Tabletop-O5 --seed 1 --skills 3 --out docs/manip_skills.gif

clean:
	rm -rf $(VENV) .pytest_cache

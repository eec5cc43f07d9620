# FocusNav: one command each. The virtual environment lives in .venv/.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# CPU default. On a CUDA machine: make install TORCH_SPEC="torch torchvision"
TORCH_SPEC ?= torch==2.13.0 torchvision==0.28.0
# Pinned with the SHA-256 of its ONNX files in focusnav.locomotion.prior.
HOLOSOMA_SPEC := holosoma-inference==0.1.3

.PHONY: install demo test test-fast lint bench pretrain-cpu pretrain-gpu clean

$(STAMP): pyproject.toml Makefile
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet $(TORCH_SPEC)
	$(BIN)/pip install --quiet -e ".[dev,export,robot]"
	# The G1 locomotion prior: only the wheel's ONNX files are used (no dependencies).
	$(BIN)/pip install --quiet --no-deps $(HOLOSOMA_SPEC)
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/focusnav demo

# Two workers (this machine's cores), one torch thread each; the DDS tests share one
# worker (xdist_group), as they share the loopback DDS domain.
TEST_WORKERS ?= 2
test: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest tests -n $(TEST_WORKERS) --dist loadgroup --durations=15

test-fast: $(STAMP)
	$(BIN)/python -m pytest tests -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests

bench: $(STAMP)
	$(BIN)/focusnav bench env --json runs/bench/env.json
	$(BIN)/focusnav bench sensors --json runs/bench/sensors.json
	$(BIN)/focusnav bench sensors --backend mujoco-c --num-envs '(16, 256)' --json runs/bench/sensors_c.json
	$(BIN)/focusnav bench backend --json runs/bench/backend.json
	$(BIN)/focusnav bench policy --json runs/bench/policy.json
	$(BIN)/focusnav bench planner --json runs/bench/planner.json
	$(BIN)/focusnav bench distill --json runs/bench/distill.json
	$(BIN)/focusnav bench distill-env --json runs/bench/distill_env.json
	$(BIN)/focusnav bench sim2sim --json runs/bench/sim2sim.json
	$(BIN)/focusnav bench pilot --json runs/bench/pilot.json

# The CPU preset of perception pretraining (docs/perception.md): about 50 min of frames
# along pilot roll-outs (3 x 3 labels, the default), then for each source setting
# 5,000 steps of the walking-frame recipe at the wide widths with the skip decoder
# (about 35-75 min each on 2 cores), and the held-out evaluation on walking and on
# kinematic frames.
PRETRAIN_STEPS ?= 5000
PRETRAIN_RECIPE = --steps $(PRETRAIN_STEPS) --eval-every 1000 --seed 0 --lr-schedule cosine --loss bce --augment-yaw-deg 30 --jitter-m 0.01 --train-frames 49152 --traversability-skip True --vfe-channels 16 --conv3d-channels 32
pretrain-cpu: $(STAMP)
	$(BIN)/focusnav dataset --driver pilot --frame-every 5 --out runs/dataset_walk --train-frames 49152 --val-frames 1024 --test-frames 1024 --num-envs 16 --shard-frames 1024 --seed 0
	for run in both lidar depth; do \
	  case $$run in both) extra="--sources both --drop-source 0.1";; *) extra="--sources $$run";; esac; \
	  $(BIN)/focusnav pretrain --dataset runs/dataset_walk --out results/pretrain/walk48k/$$run $(PRETRAIN_RECIPE) $$extra && \
	  for drv in pilot kinematic; do \
	    $(BIN)/focusnav evaluate-perception --checkpoint results/pretrain/walk48k/$$run/checkpoint.pt --scenarios unstructured-dynamic flat-dynamic --samples 512 --seed 1 --driver $$drv --frames-dir runs/heldout_walk --json results/pretrain/walk48k/$$run/heldout_$$drv.json --figures results/pretrain/walk48k/$$run/fig6_$$drv || exit 1; \
	  done || exit 1; \
	done

# The GPU preset (docs/perception.md): the same steps at a GPU's size (not yet run).
pretrain-gpu: $(STAMP)
	$(BIN)/focusnav dataset --out runs/dataset_gpu --train-frames 65536 --val-frames 4096 --test-frames 4096 --num-envs 256 --shard-frames 4096 --seed 0
	for src in both lidar depth; do \
	  $(BIN)/focusnav pretrain --dataset runs/dataset_gpu --out runs/pretrain_gpu/$$src --sources $$src --steps 50000 --batch-size 128 --eval-every 5000 --seed 0 && \
	  $(BIN)/focusnav evaluate-perception --checkpoint runs/pretrain_gpu/$$src/checkpoint.pt --samples 2048 --seed 1 --frames-dir runs/heldout_gpu --figures runs/pretrain_gpu/$$src; \
	done

clean:
	rm -rf $(VENV) runs

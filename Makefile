# `make demo` and `make test` set up .venv/ on first use (Python >= 3.12) and then run.
export MUJOCO_GL ?= egl
export HF_HUB_OFFLINE ?= 1

.PHONY: demo test lint bench bench-learning bench-oxe bench-libero

.venv/.installed: pyproject.toml scripts/bootstrap.sh
	./scripts/bootstrap.sh

demo: .venv/.installed
	.venv/bin/clip-rt-demo

test: .venv/.installed
	.venv/bin/python -m pytest

lint: .venv/.installed
	.venv/bin/ruff check . && .venv/bin/ruff format --check .

bench: .venv/.installed
	.venv/bin/python benchmarks/bench_inference.py
	.venv/bin/python benchmarks/bench_clip_rt_plus.py
	.venv/bin/python benchmarks/bench_env.py
	.venv/bin/python benchmarks/bench_train_step.py

# CIL against a cross-entropy classifier on the same tower (about 25 minutes on 2 cores)
bench-learning: .venv/.installed
	.venv/bin/python benchmarks/bench_learning.py

# CLIP-RT+ on LIBERO end to end: scripted demos, conversion, lerobot-train, lerobot-eval (see benchmarks/README.md)
bench-libero: .venv/.installed
	.venv/bin/python benchmarks/bench_libero.py

# TensorFlow lives only in the benchmark's own environment, for the comparison
benchmarks/.tf-venv/bin/python:
	"$$(.venv/bin/python -c 'import sys; print(sys._base_executable)')" -m venv benchmarks/.tf-venv
	benchmarks/.tf-venv/bin/python -m pip install --quiet tensorflow-cpu tensorflow-datasets

bench-oxe: .venv/.installed benchmarks/.tf-venv/bin/python
	.venv/bin/python benchmarks/bench_oxe.py

# `make demo` and `make test` set up .venv/ on first use (Python >= 3.12) and then run.
export MUJOCO_GL ?= egl
export HF_HUB_OFFLINE ?= 1

.PHONY: demo test lint bench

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
	.venv/bin/python benchmarks/bench_env.py

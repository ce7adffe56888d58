# mofeas: the README's commands. Each target does its own set-up through tools/setup.sh.
PY := .venv/bin/python
JOBS ?= 2

.PHONY: setup demo test test-cpp test-python bench clean

setup:
	@bash tools/setup.sh

demo: setup
	$(PY) tools/demo.py

test: setup
	ctest --test-dir build/wheel --output-on-failure -j $(JOBS)
	$(PY) -m pytest -q tests/python

test-cpp: setup
	ctest --test-dir build/wheel --output-on-failure -j $(JOBS)

test-python: setup
	$(PY) -m pytest -q tests/python

bench: setup
	$(PY) tools/bench_core.py
	$(PY) tools/bench_labeller.py
	$(PY) tools/bench_synth.py --preset full --scenes 4 --workers $(JOBS) --accuracy
	$(PY) tools/bench_models.py
	$(PY) tools/bench_cascade.py --families nnet,conv3d,ptx --out out/bench_cascade.json

clean:
	rm -rf build .venv

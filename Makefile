# mofeas: the README's commands. Each target does its own set-up through tools/setup.sh.
PY := .venv/bin/python
JOBS ?= 2

.PHONY: setup demo test test-fast test-cpp test-python lint lint-only format bench clean

setup:
	@bash tools/setup.sh

demo: setup
	$(PY) tools/demo.py

# Every tier and the lint.
test: setup lint-only
	ctest --test-dir build/wheel --output-on-failure -j $(JOBS)
	$(PY) -m pytest -q tests/python

# The edit-test loop: the C++ tests and the Python tests not marked slow (tests/README.md).
test-fast: setup
	ctest --test-dir build/wheel --output-on-failure -j $(JOBS)
	$(PY) -m pytest -q -n $(JOBS) --dist loadfile -m "not slow" tests/python

# ruff (lint and format) on the Python, clang-format (dry run) on the C++; `make format` fixes both.
lint: setup lint-only

lint-only:
	$(PY) -m ruff check python tests tools experiments examples cmake
	$(PY) -m ruff format --check python tests tools experiments examples cmake
	git ls-files '*.cpp' '*.hpp' | xargs .venv/bin/clang-format --dry-run --Werror

format: setup
	$(PY) -m ruff check --fix python tests tools experiments examples cmake
	$(PY) -m ruff format python tests tools experiments examples cmake
	git ls-files '*.cpp' '*.hpp' | xargs .venv/bin/clang-format -i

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

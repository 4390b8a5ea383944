# The two commands of README.md: `make demo` and `make test`.  Both set
# everything up first (scripts/setup.sh: idempotent, fast when done), then
# check it (`mdfpyomo doctor`: a broken set-up stops here, naming the fix).
PY := .venv/bin/python

.PHONY: setup doctor demo test test-slow open-loop table1 table2 mip bench clean

setup:
	@bash scripts/setup.sh

doctor: setup
	.venv/bin/mdfpyomo doctor

demo: doctor
	$(PY) studies/closed_loop/run.py --out results/closed_loop

# two pytest-xdist processes, each test file on one of them (its module-scoped
# set-ups are built once); plain `.venv/bin/pytest` runs in one process
test: doctor
	.venv/bin/pytest -q -n 2 --dist loadscope

test-slow: setup
	.venv/bin/pytest -q -m slow -n 2 --dist loadscope

open-loop: setup
	$(PY) studies/open_loop/run.py --out results/open_loop

# the paper's Tables I and II (docs/compensation.md); WORKERS processes
WORKERS ?= 2
table1: doctor
	.venv/bin/mdfpyomo study table1 --out results/table1 --workers $(WORKERS)

table2: doctor
	.venv/bin/mdfpyomo study table2 --out results/table2 --seeds 5 --workers $(WORKERS)

# MIP against the smooth methods (docs/mip.md); needs the [mip] extra
mip: doctor
	.venv/bin/mdfpyomo study mip --out results/mip --workers $(WORKERS)

bench: setup
	$(PY) benchmarks/model_build.py
	$(PY) benchmarks/plant_step.py
	$(PY) benchmarks/loop_step.py
	$(PY) benchmarks/nmpc_model_loop.py
	$(PY) benchmarks/fit.py

clean:
	rm -rf results .pytest_cache

# Every target creates and uses the local virtual environment .venv; nothing else is assumed.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run train test test-fast wheel lock bench protocol compare format clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

## run: the main job — the training service on http://127.0.0.1:8000 (API + 2 workers,
## SQLite file mofql.db, migrations applied first); Ctrl-C stops it
run: $(STAMP)
	$(BIN)/mofql serve

## train: a short local training run that prints its outcome and writes policy.npz
train: $(STAMP)
	$(BIN)/mofql train --episodes 300 --out policy.npz
	$(BIN)/mofql evaluate policy.npz

## test: lint, type check and the whole test suite, in TEST_PROCESSES processes (3: 22-25
## min on a 2-core machine, 44 in one process; README, Development)
TEST_PROCESSES ?= 3
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -n $(TEST_PROCESSES) --dist loadgroup

## wheel: dist/mofql-0.1.0-py3-none-any.whl, the package with its migrations and dashboard
## (built afresh: a build/ left from an earlier build would put its stale files in)
wheel: $(STAMP)
	rm -rf build dist
	$(BIN)/python -m pip wheel --quiet --no-deps . -w dist

## lock: requirements.lock, the versions the Docker image installs: the wheel with its server,
## postgres and ray extras installed in a new virtual environment, frozen
lock: wheel
	$(PYTHON) -m venv build/lock
	build/lock/bin/python -m pip install --quiet "$$(ls dist/mofql-*.whl)[server,postgres,ray]"
	printf '%s\n' \
	    '# The versions the Docker image installs (pip install -c requirements.lock): the wheel' \
	    '# with its server, postgres and ray extras installed in a new virtual environment of' \
	    '# Python 3.11 on Linux x86_64, frozen. `make lock` makes it again.' > requirements.lock
	build/lock/bin/python -m pip freeze --exclude mofql >> requirements.lock
	rm -rf build/lock

## test-fast: the unit tier alone (in-process tests: no service, PostgreSQL, Ray or browser)
test-fast: $(STAMP)
	$(BIN)/python -m pytest -m unit -q

## bench: the performance harness (needs moocore); writes docs/performance.md
bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python -m benchmarks.run

## protocol: the paper's 125-cell protocol on 2 processes (about 1.5 hours), then the report
protocol: $(STAMP)
	$(BIN)/python -m benchmarks.protocol --workers 2
	$(BIN)/python -m benchmarks.run --only report

## compare: the final report docs/quality.md (MO-FQL default and paper, scalarised FQL, the
## controllers, the planner, the paper preset's sweeps, every scenario; 5 seeds, 200 starts of
## the test stream; about an hour on 2 cores)
compare: $(STAMP)
	$(BIN)/mofql compare --claims --scenarios all --stream test --final --beam 128 --out docs

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

clean:
	rm -rf $(VENV) build dist policy.npz .pytest_cache mofql.db mofql.db-wal mofql.db-shm

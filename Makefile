# All a user types on a fresh machine: `make generate && make simulate`, `make test`.
# The targets make and use a project-local virtual environment (.venv).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv generate simulate test test-fast bench figures docs clean export

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

generate: $(STAMP)
	$(PY) -m actcrc generate

simulate: $(STAMP)
	$(PY) -m actcrc simulate

# pytest-xdist over every core (work stealing: a worker whose tests are done takes some of the
# other's); the workers share one folder of libraries, each built once under a file lock
XDIST := -n auto --dist worksteal

test: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q $(XDIST) --durations=20

# the contributor's quick loop: no cold builds of large plants, no exports compiled, no catalog
test-fast: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q $(XDIST) -m "not slow" --durations=10

bench: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(PY) -m bench

figures: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(PY) -m actcrc figures --docs

# the documentation site into site/ (mkdocs build --strict): the reference pages generated from
# the code, every tutorial run for its figures (a few minutes: it builds what they use)
docs: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(PY) -m actcrc.docsite all

clean:
	rm -rf generated/*/ generated/.tmp-* generated/.lock-* generated/.objects results site

# a standalone C controller: make export PLANT=flexible_tr ARGS="--algorithm exact --adaptive"
PLANT ?= flexible_tr
ARGS ?= --algorithm exact --adaptive
export: $(STAMP)
	$(PY) -m actcrc export $(PLANT) $(ARGS)

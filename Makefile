# `make test` and `make demo` work on a fresh machine with only Python 3.10+ and pip:
# they build their own virtual environment in .venv first.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_STAMP := $(VENV)/.installed-demo

.PHONY: install test corpus lint demo bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# The demo needs only scanbatch and its plot extra (matplotlib), not the test tools.
$(DEMO_STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[plot]'
	touch $(DEMO_STAMP)

install: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check scanbatch tests bench examples

test: lint
	$(BIN)/python -m pytest -n 2 -q

# The whole corpus of other tools' recordings (tests/io/test_corpus.py; `make test` runs its fast part).
corpus: $(STAMP)
	$(BIN)/python -m pytest -n 2 -q -m corpus tests/io/test_corpus.py

demo: $(DEMO_STAMP)
	mkdir -p examples/out
	$(BIN)/scanbatch info examples/office.mcap
	$(BIN)/scanbatch filter examples/office.mcap examples/out/office_filtered.mcap --chain examples/chain.yaml --force \
		--report examples/out/office_report.html
	$(BIN)/scanbatch plot examples/office.mcap --chain examples/chain.yaml --index 200 -o examples/out/office_scan200.png
	$(BIN)/scanbatch info examples/out/office_filtered.mcap

bench: $(STAMP)
	$(BIN)/python bench/run.py
	$(BIN)/python bench/fleet.py

clean:
	rm -rf $(VENV) examples/out bench/out .pytest_cache .ruff_cache

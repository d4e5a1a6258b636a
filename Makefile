# Two entry points for a fresh machine: `make demo` and `make test`.
# Both create .venv on first use; torch is installed first and pinned to the CPU build on disk.
PY := .venv/bin/python
STAMP := .venv/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[test]'
	touch $(STAMP)

# Every shipped policy on every backend and target: report/report.md, report.json, pictures.
demo: $(STAMP)
	.venv/bin/snncompile demo

# The dependency rule (import contracts in pyproject.toml) and ruff run before the tests.
lint: $(STAMP)
	.venv/bin/lint-imports
	.venv/bin/ruff check .

test: lint
	$(PY) -m pytest tests

bench: $(STAMP)
	.venv/bin/snncompile bench env --json

clean:
	rm -rf .venv build *.egg-info

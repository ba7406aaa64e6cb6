#!/usr/bin/env bash
# Install the project with its test extras into .venv and run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install --quiet -e '.[test]'
.venv/bin/ruff check .
.venv/bin/lint-imports          # architecture contracts (pyproject.toml [tool.importlinter])
.venv/bin/mypy                  # ecu, plant, dbc, faults, sil (pyproject.toml [tool.mypy])
.venv/bin/python -m pytest -q "$@"

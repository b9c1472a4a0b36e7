#!/usr/bin/env bash
# The test command: set up .venv (scripts/bootstrap.sh), make sure PostgreSQL and Redis answer
# on 127.0.0.1 (scripts/services.sh, never fatal), lint, then run the whole suite.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/bootstrap.sh
bash scripts/services.sh || echo "services: scripts/services.sh failed; continuing without it"
.venv/bin/ruff check app device tests bench
.venv/bin/python -m pytest "$@"

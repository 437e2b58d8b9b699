#!/usr/bin/env bash
# Set up (first run only), then run the full test suite on all cores.
# Extra arguments go to pytest, e.g. `scripts/test.sh -m "not slow"` for a quick run.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
exec .venv/bin/python -m pytest -n "${MESHWRIGHT_TEST_WORKERS:-auto}" "$@"

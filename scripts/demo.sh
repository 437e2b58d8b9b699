#!/usr/bin/env bash
# Set up (first run only), then run the demo on the built-in synthetic scene.
# Usage: scripts/demo.sh [OUT_DIR] [more meshwright demo options]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
out=${1:-demo_out}
shift || true
exec .venv/bin/meshwright demo --out "$out" "$@"

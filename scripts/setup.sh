#!/usr/bin/env bash
# Idempotent set-up: a virtual environment in .venv with meshwright and its test tools,
# plus the one system library Open3D needs (Debian's libusb-1.0-0). Safe to run repeatedly.
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-}
if [ -z "$PY" ]; then
  for cand in python3.11 python3.12 python3.13 python3; do
    if command -v "$cand" >/dev/null 2>&1 &&
       "$cand" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)'; then
      PY=$cand; break
    fi
  done
fi
[ -n "$PY" ] || { echo "meshwright needs Python >= 3.11 (none found on PATH)" >&2; exit 1; }

# Open3D 0.20 loads libusb-1.0.so.0 at import time.
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  if command -v apt-get >/dev/null 2>&1; then
    SUDO=""; [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1 && SUDO="sudo"
    echo "installing Debian package libusb-1.0-0 (needed by Open3D)" >&2
    $SUDO apt-get update -qq >/dev/null && $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
  else
    echo "warning: libusb-1.0 not found; install it with your system's package manager" >&2
  fi
fi

if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
stamp=.venv/.meshwright-installed
want=$(sha256sum pyproject.toml | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  .venv/bin/python -m pip install -q --upgrade pip
  # opencv-contrib-python-headless ships the same cv2 module: never keep both.
  if .venv/bin/python -m pip show -q opencv-python-headless >/dev/null 2>&1; then
    .venv/bin/python -m pip uninstall -q -y opencv-python-headless
  fi
  .venv/bin/python -m pip install -q -e ".[dev]"
  echo "$want" > "$stamp"
fi

# Compile the RGB-D pipeline's numba kernels once into numba's cache (minutes on a fresh
# machine; seconds when cached), so the first `meshwright demo` does not pay for it.
kstamp=.venv/.meshwright-kernels
kwant=$(cat src/meshwright/rgbd/*.py src/meshwright/pipelines/rgbd*.py | sha256sum | cut -d' ' -f1)
if [ ! -f "$kstamp" ] || [ "$(cat "$kstamp")" != "$kwant" ]; then
  echo "compiling meshwright's numba kernels (once)" >&2
  .venv/bin/python -m meshwright._warmup >&2
  echo "$kwant" > "$kstamp"
fi

#!/usr/bin/env bash
# Idempotent set-up for a fresh machine: system library, .venv/, pinned torch, the project.
# A second run only checks (a stamp of pyproject.toml's hash skips the pip steps).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"

# 1. open3d needs libusb-1.0 at import time (design brief, field notes).
if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing libusb-1.0-0 (needed by open3d)"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0 >/dev/null
  else
    echo "setup: open3d needs the system library libusb-1.0." >&2
    echo "       Install it, e.g. 'sudo apt-get install libusb-1.0-0' (Debian/Ubuntu)," >&2
    echo "       'sudo dnf install libusb1' (Fedora), then run this again." >&2
    exit 1
  fi
fi

# 2. The virtual environment at .venv/ (Python >= 3.11).
python=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$python" -c 'import sys; sys.exit(sys.version_info < (3, 11))' || {
    echo "setup: Python >= 3.11 is needed ($python is $("$python" --version 2>&1))" >&2; exit 1; }
  echo "setup: creating .venv/"
  "$python" -m venv .venv
fi

# 3. torch first, pinned and alone: an unpinned torch pulls a multi-GB CUDA build. Then every
#    other package at the version and hash of requirements.lock (refreshed by scripts/lock.sh),
#    then fruitmap itself without dependencies. The lock is for CPython 3.11 on x86_64 Linux;
#    elsewhere the ranges of pyproject.toml are resolved instead (with a warning).
stamp=.venv/.fruitmap-setup
want=$(cat pyproject.toml requirements.lock | sha256sum | cut -d' ' -f1)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  .venv/bin/python -m pip install -q --upgrade pip
  if ! .venv/bin/python -c 'import torch' 2>/dev/null; then
    echo "setup: installing torch==2.13.0"
    .venv/bin/python -m pip install -q --no-deps torch==2.13.0
  fi
  if [ "$(uname -s)-$(uname -m)" = Linux-x86_64 ] &&
     .venv/bin/python -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
    echo "setup: installing the locked dependencies (requirements.lock, hashes checked)"
    .venv/bin/python -m pip install -q --require-hashes -r requirements.lock
    echo "setup: installing fruitmap (editable)"
    .venv/bin/python -m pip install -q --no-deps -e .
    .venv/bin/python -m pip check
  else
    echo "setup: requirements.lock is for CPython 3.11 on x86_64 Linux; installing from the" \
      "ranges of pyproject.toml instead (versions may differ from the tested ones)" >&2
    .venv/bin/python -m pip install -q torch==2.13.0
    .venv/bin/python -m pip install -q -e ".[dev]"
  fi
  echo "$want" > "$stamp"
fi

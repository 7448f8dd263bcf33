#!/usr/bin/env bash
# Refreshes requirements.lock: every package `make setup` installs (but torch), pinned, with hashes.
#
#   bash scripts/lock.sh          # after editing the dependencies in pyproject.toml
#
# The lock is for the machines the project runs and tests on: CPython 3.11 on x86_64 Linux
# (glibc >= 2.35, as open3d 0.20's wheels need). torch is left out: set-up installs the pinned
# CPU build first (design brief, field notes), and the lock holds the CPU build's own
# dependencies, so the resolver must see that build: FIND_LINKS names a folder holding
# torch-2.13.0+cpu (default: pip's configured find-links, /opt/wheels on our machines).
# uv is pinned so that the same inputs give the same file; it runs from a throwaway venv.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
uv_version=0.13.15
find_links=${FIND_LINKS:-$(python3 -m pip config get global.find-links 2>/dev/null || true)}
find_links=${find_links:-/opt/wheels}
if ! ls "$find_links"/torch-2.13.0+cpu-*.whl >/dev/null 2>&1; then
  echo "lock: no torch-2.13.0+cpu wheel in $find_links; set FIND_LINKS=DIR to a folder with one" >&2
  exit 1
fi
tool=$(mktemp -d)
trap 'rm -rf "$tool"' EXIT
python3 -m venv "$tool"
"$tool/bin/python" -m pip install -q "uv==$uv_version"
"$tool/bin/uv" pip compile pyproject.toml --extra dev --generate-hashes --no-header \
  --python-version 3.11 --python-platform x86_64-manylinux_2_35 \
  --find-links "$find_links" --no-emit-package torch -o "$tool/body.txt" -q
{
  echo "# requirements.lock: made by 'bash scripts/lock.sh' (uv $uv_version pip compile, with hashes)."
  echo "# CPython 3.11, x86_64 Linux (manylinux_2_35). torch==2.13.0 (CPU) is installed before it."
  echo "# dependencies-sha256: $(.venv/bin/python scripts/dependencies_digest.py 2>/dev/null || python3 scripts/dependencies_digest.py)"
  cat "$tool/body.txt"
} > requirements.lock
echo "lock: wrote requirements.lock ($(grep -cE '^[A-Za-z0-9].*==' requirements.lock) packages)"

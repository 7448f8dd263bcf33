#!/usr/bin/env bash
# The test suite: lint, format, generated-code freshness, then pytest. Run after scripts/setup.sh.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"

echo "== ruff check"
.venv/bin/ruff check .
echo "== ruff format --check"
.venv/bin/ruff format --check .

echo "== generated code is fresh (proto/ -> fruitmap/v1)"
fresh=$(mktemp -d)
trap 'rm -rf "$fresh"' EXIT
scripts/gen_proto.sh "$fresh"
for f in "$fresh"/fruitmap/v1/*_pb2*.py*; do
  if ! cmp -s "$f" "fruitmap/v1/$(basename "$f")"; then
    echo "fruitmap/v1/$(basename "$f") is stale: run scripts/gen_proto.sh and commit" >&2
    exit 1
  fi
done

echo "== pytest"
.venv/bin/python -m pytest "$@"

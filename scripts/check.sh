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

# The tests marked `numeric` once more on another numeric path: ATen's kernels without
# vectorisation, MKL's and OpenBLAS's kernels of another CPU, 2 torch threads. Each changes the
# fits' floating-point results here as another machine's CPU would, so a test that hinges on
# one machine's rounding fails here rather than on someone else's machine
# (docs/decisions/001-portable-tests.md). Skipped when pytest was given arguments.
if [ $# -eq 0 ]; then
  echo "== pytest -m numeric, on another numeric path"
  ATEN_CPU_CAPABILITY=default MKL_CBWR=COMPATIBLE OPENBLAS_CORETYPE=Haswell \
    FRUITMAP_TEST_TORCH_THREADS=2 .venv/bin/python -m pytest -m numeric -q
fi

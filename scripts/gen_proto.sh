#!/usr/bin/env bash
# Regenerates fruitmap/v1/*_pb2*.py from proto/ (the generated code is committed; CI checks it is fresh).
# Usage: scripts/gen_proto.sh [OUT_ROOT]   (default: the repository root)
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-$root}
python=${PYTHON:-$root/.venv/bin/python}
mkdir -p "$out/fruitmap/v1"
"$python" -m grpc_tools.protoc -I"$root/proto" \
  --python_out="$out" --pyi_out="$out" --grpc_python_out="$out" \
  "$root"/proto/fruitmap/v1/*.proto

#!/usr/bin/env bash
# One run on a GPU machine (issue 16): install the CUDA extra, compile every kernel for this
# GPU, verify on the device, benchmark the device against this machine's CPU. Figures go to
# ${OUT:-reports/bench}: cuda-compile.txt, verify-cuda.txt, cuda.md, cuda.json.
# Run from the repository root: bash lab/device_check.sh
set -euo pipefail
OUT=${OUT:-reports/bench}
mkdir -p "$OUT"
PY=${PYTHON:-python3}
if [ ! -x .venv-gpu/bin/python ]; then "$PY" -m venv .venv-gpu; fi
.venv-gpu/bin/python -m pip install --quiet -e ".[cuda]"
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
CC=$(.venv-gpu/bin/python -c "from numba import cuda; print('%d.%d' % cuda.get_current_device().compute_capability)")
.venv-gpu/bin/python -m lab.cuda_compile --cc "$CC" | tee "$OUT/cuda-compile.txt"
.venv-gpu/bin/grainlab verify --device cuda --quick | tee "$OUT/verify-cuda.txt"
STATE=${STATE:-$(.venv-gpu/bin/python -c "from lab.bench.states import reference_dir; print(reference_dir() or '')")/dense_11700.csv}
.venv-gpu/bin/grainlab bench --device cuda --state "$STATE" --tiled 100000 --tiled 1000000 -o "$OUT"

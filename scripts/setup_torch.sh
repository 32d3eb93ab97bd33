#!/usr/bin/env bash
# Sets up PyTorch for scripts/bench_train_torch.py (the PyTorch side of the trainer's train_step bench).
# Idempotent: the venv is reused and pip is skipped when the pinned torch and numpy already import.
# Prints the venv's python path on the last line of stdout.
#
#   TORCH_VENV           venv directory (default .venv-torch in the repository root)
#   PYTHON               interpreter used to create the venv (default python3; needs >= 3.10)
#   TORCH_INDEX_URL      index of the CPU-only wheels (default https://download.pytorch.org/whl/cpu, ~200 MB)
#   TORCH_PYPI_FALLBACK  1 (default): when that index cannot be reached, install PyPI's torch, which is
#                        the CUDA build (~5 GB with its nvidia-* wheels; it runs on the CPU all the same);
#                        0: fail instead
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${TORCH_VENV:-$ROOT/.venv-torch}"
PYTHON="${PYTHON:-python3}"
INDEX="${TORCH_INDEX_URL:-https://download.pytorch.org/whl/cpu}"
FALLBACK="${TORCH_PYPI_FALLBACK:-1}"

TORCH_VER=2.15.0
NUMPY_VER=2.4.6

log() { echo "[setup_torch] $*" >&2; }

if [ ! -x "$VENV/bin/python" ]; then
  log "creating venv $VENV"
  "$PYTHON" -m venv "$VENV"
fi
PY="$(cd "$VENV" && pwd)/bin/python"

installed() {
  "$PY" - "$TORCH_VER" "$NUMPY_VER" <<'PYEOF' 2>/dev/null
import sys
import numpy, torch
ok = torch.__version__.split("+")[0] == sys.argv[1] and numpy.__version__ == sys.argv[2]
sys.exit(0 if ok else 1)
PYEOF
}

pip_q() { "$PY" -m pip install --disable-pip-version-check -q "$@" >&2; }

if installed; then
  log "torch $TORCH_VER and numpy $NUMPY_VER present"
else
  pip_q "numpy==$NUMPY_VER"
  log "installing torch $TORCH_VER from $INDEX"
  # The CPU index also serves torch's pure-Python dependencies. A short timeout and no retries, so
  # that an unreachable index fails in seconds.
  if ! pip_q --timeout 20 --retries 0 --index-url "$INDEX" "torch==$TORCH_VER"; then
    if [ "$FALLBACK" != 1 ]; then
      log "could not install torch from $INDEX (TORCH_PYPI_FALLBACK=0)"
      exit 1
    fi
    log "$INDEX unreachable: installing PyPI's torch $TORCH_VER (CUDA build, ~5 GB with its nvidia-* wheels)"
    pip_q "torch==$TORCH_VER"
  fi
fi

log "checking imports"
"$PY" - >&2 <<'PYEOF'
import numpy, torch
print("torch", torch.__version__, "numpy", numpy.__version__, "threads", torch.get_num_threads(),
      "mkldnn", torch.backends.mkldnn.is_available())
PYEOF

echo "$PY"

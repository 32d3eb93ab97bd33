#!/usr/bin/env bash
# Sets up the peer renderers used by scripts/bench_peers.py (pyrender on OSMesa, Mitsuba 3).
# Idempotent: system packages are installed only when missing, the venv is reused, and pip skips
# what is already satisfied. Prints the venv's python path on the last line of stdout.
#
#   PEERS_VENV   venv directory (default .venv-peers, relative to the current directory)
#   PYTHON       interpreter used to create the venv (default python3; needs >= 3.9)
set -euo pipefail

VENV="${PEERS_VENV:-.venv-peers}"
PYTHON="${PYTHON:-python3}"

# Pinned versions verified together (Debian 12, CPython 3.11, 2 cores).
MITSUBA_VER=3.9.1
DRJIT_VER=1.5.0
PYRENDER_VER=0.1.45
# pyrender 0.1.45 pins PyOpenGL==3.1.0, which lacks OSMesaCreateContextAttribs (pyrender's OSMesa
# platform calls it), so pip cannot satisfy both: pyrender goes in with --no-deps and its other
# requirements are pinned here explicitly (this is the set `pip freeze` showed working).
PYOPENGL_VER=3.1.7
PY_DEPS=(
  "numpy==2.4.6" "trimesh==5.2.4" "pillow==13.0.0" "scipy==1.17.1"
  "networkx==3.6.1" "imageio==2.38.2" "freetype-py==2.5.1" "six==1.17.0" "pyglet==2.1.19"
)

log() { echo "[setup_peers] $*" >&2; }

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi
}

apt_missing=()
for pkg in libosmesa6 libllvm19; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    apt_missing+=("$pkg")
  fi
done
if [ "${#apt_missing[@]}" -gt 0 ]; then
  log "installing system packages: ${apt_missing[*]}"
  if ! as_root apt-get install -y --no-install-recommends "${apt_missing[@]}" >&2; then
    log "apt-get install failed; refreshing the package lists and retrying"
    as_root apt-get update >&2
    as_root apt-get install -y --no-install-recommends "${apt_missing[@]}" >&2
  fi
else
  log "system packages present: libosmesa6 libllvm19"
fi

if [ ! -x "$VENV/bin/python" ]; then
  log "creating venv $VENV"
  "$PYTHON" -m venv "$VENV"
fi
PY="$(cd "$VENV" && pwd)/bin/python"

pip_q() { "$PY" -m pip install --disable-pip-version-check -q "$@" >&2; }
pip_q "${PY_DEPS[@]}" "mitsuba==$MITSUBA_VER" "drjit==$DRJIT_VER" "PyOpenGL==$PYOPENGL_VER"
pip_q --no-deps "pyrender==$PYRENDER_VER"

log "checking imports"
PYOPENGL_PLATFORM=osmesa "$PY" - >&2 <<'PYEOF'
import mitsuba as mi, pyrender, OpenGL, trimesh, numpy
import drjit as dr
mi.set_variant("llvm_ad_rgb")  # needs LLVM >= 16 for Mitsuba's kernels: libllvm19 above
llvm = dr.detail.llvm_version()
print("Dr.Jit LLVM", ".".join(map(str, llvm)))
if llvm[0] < 16:
    print("warning: Dr.Jit picked an old LLVM; set DRJIT_LIBLLVM_PATH to libLLVM.so.19.1")
print("mitsuba", mi.__version__, "variants", ",".join(v for v in mi.variants() if "rgb" in v and "mono" not in v))
print("pyrender", pyrender.__version__, "PyOpenGL", OpenGL.__version__, "trimesh", trimesh.__version__,
      "numpy", numpy.__version__)
PYEOF

echo "$PY"

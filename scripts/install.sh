#!/usr/bin/env bash
# Installs everything graspfactory needs on a fresh Debian machine with Python 3.11:
# the Debian libraries (Open3D needs libusb; MuJoCo's headless renderer needs EGL/OSMesa; the report test opens
# its HTML page in Chromium) and a virtual environment with the project in it.
#
#   scripts/install.sh            .venv from requirements.lock: exactly the set CI tested (the default)
#   scripts/install.sh --newest   the newest versions pyproject.toml's ranges allow (CI's second run)
#   VENV=DIR scripts/install.sh   another environment folder (default .venv)
#
# torch==2.13.0 (the local CPU wheel) is installed first in both modes. Safe to rerun: an environment that
# already matches is left alone; one whose lock or pyproject changed is brought up to date.
set -euo pipefail
cd "$(dirname "$0")/.."

MODE=locked
case "${1:-}" in
  --newest) MODE=newest ;;
  "") ;;
  *) echo "usage: scripts/install.sh [--newest]" >&2; exit 2 ;;
esac
VENV="${VENV:-.venv}"
PYTHON="${PYTHON:-python3}"
APT_PACKAGES=(libusb-1.0-0 libgl1 libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 libgomp1 libx11-6 chromium)

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if ((${#missing[@]})); then
  if [[ $(id -u) -ne 0 ]]; then SUDO=sudo; else SUDO=; fi
  echo "[install] Debian packages: ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if [[ ! -x $VENV/bin/python ]]; then
  echo "[install] creating $VENV with $($PYTHON --version)"
  "$PYTHON" -m venv "$VENV"
fi
PY="$VENV/bin/python"
pip() { "$PY" -m pip "$@" 2>&1 | { grep -v "^WARNING: Location" || true; }; return "${PIPESTATUS[0]}"; }
# the editable build's setuptools warnings are noise to a user: shown only when the build fails
pip_quiet() { local log; log=$(mktemp); "$PY" -m pip "$@" >"$log" 2>&1 || { cat "$log"; rm -f "$log"; return 1; }; rm -f "$log"; }

stamp=$VENV/.graspfactory-installed
if [[ -f $stamp && $(cat "$stamp") == "$MODE" && ! pyproject.toml -nt $stamp && ! requirements.lock -nt $stamp \
      && ! scripts/install.sh -nt $stamp ]]; then
  echo "[install] ready: $VENV ($MODE; $("$PY" -c 'import torch; print("torch", torch.__version__)'))"
  exit 0
fi

# MuJoCo 4 split its package (mujoco, mujoco-core, mujoco-studio): upgrading a MuJoCo 3 environment in place, or
# going back, leaves it broken, so a change of major version uninstalls the old one first
want_mujoco=$(sed -nE 's/^mujoco==([0-9]+)\..*/\1/p' requirements.lock)
if [[ $MODE == newest ]]; then  # the newest major below pyproject's cap
  want_mujoco=$(( $(sed -nE 's/.*"mujoco>=[^,]*,<([0-9]+)".*/\1/p' pyproject.toml) - 1 ))
fi
have_mujoco=$("$PY" -c 'import importlib.metadata as m; print(m.version("mujoco").split(".")[0])' 2>/dev/null || true)
if [[ -n $have_mujoco && $have_mujoco != "$want_mujoco" ]]; then
  echo "[install] MuJoCo $have_mujoco -> $want_mujoco: uninstalling the old one first"
  pip uninstall -q -y mujoco mujoco-core mujoco-studio mujoco-studio-wasm
fi

echo "[install] Python packages ($MODE): torch==2.13.0 (CPU wheel) first, then the rest, then the project"
if [[ $MODE == locked ]]; then
  pip install -q "$(grep '^pip==' requirements.lock)"
  pip install -q "torch==2.13.0"
  pip install -q -r requirements.lock
  pip_quiet install -q --no-deps -e .
else
  pip install -q --upgrade pip
  pip install -q "torch==2.13.0"
  pip_quiet install -q --upgrade --upgrade-strategy eager -e ".[dev]"
fi
"$PY" -m pip check >/dev/null || { "$PY" -m pip check; exit 1; }
"$PY" -c "import torch, mujoco, open3d, fcl, coacd, zarr, graspfactory.factory.cli"
echo "$MODE" > "$stamp"
echo "[install] ready: $VENV ($MODE; $("$PY" -c 'import torch, mujoco; print("torch", torch.__version__, "mujoco", mujoco.__version__)'))"

#!/usr/bin/env bash
# Refreshes requirements.lock: every package the install brings, direct and transitive, at an exact version.
# Resolves the newest versions pyproject.toml's ranges allow in a throw-away virtual environment (torch pinned
# to the local CPU wheel first), then freezes it. Run it (`make lock`), run `make test`, and commit the lock.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$PYTHON" -m venv "$tmp/venv"
pip=("$tmp/venv/bin/python" -m pip)
"${pip[@]}" install -q --upgrade pip 2>&1 | grep -v "^WARNING: Location" || true
"${pip[@]}" install -q "torch==2.13.0" 2>&1 | grep -v "^WARNING: Location" || true
"${pip[@]}" install -q ".[dev]" 2>&1 | grep -v "^WARNING: Location" || true
{
  echo "# graspfactory's locked install set: written by scripts/lock.sh (make lock) on $(date -u +%Y-%m-%d) with"
  echo "# $("$tmp/venv/bin/python" --version) on $(uname -m); scripts/install.sh installs exactly this (torch first, then"
  echo "# the rest, then the project with --no-deps). tests/architecture/test_lock.py checks an installed set against it."
  echo "pip==$("$tmp/venv/bin/python" -c 'import pip; print(pip.__version__)')"
  # torch's local CPU build carries the label +cpu; the pin names the release so pip takes the local wheel
  "${pip[@]}" freeze --all --exclude graspfactory --exclude pip | sed -E 's/^(torch==[0-9.]+)\+cpu$/\1/' | LC_ALL=C sort -f
} > requirements.lock.tmp
mv requirements.lock.tmp requirements.lock
echo "[lock] requirements.lock: $(grep -vc '^#' requirements.lock) packages"

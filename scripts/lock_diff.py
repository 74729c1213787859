# ruff: noqa: T201  (a command-line script prints its output)
"""Print the installed distributions whose versions differ from a lock file (``name==version`` lines).

    python scripts/lock_diff.py requirements.lock      # exit 1 when anything differs
"""

from __future__ import annotations

import importlib.metadata as md
import re
import sys
import sysconfig


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def read_lock(path: str) -> dict[str, str]:
    """``{normalised name: version}`` of a lock file's ``name==version`` lines (comments and blanks skipped)."""
    out = {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.split("#", 1)[0].strip()
            if line:
                name, _, version = line.partition("==")
                out[_norm(name.split("[")[0])] = version.strip()
    return out


def installed() -> dict[str, str]:
    """``{normalised name: version}`` of this environment's own site-packages (not of whatever else is on
    ``sys.path``), local labels (``+cpu``) dropped."""
    paths = sorted({sysconfig.get_paths()[k] for k in ("purelib", "platlib")})
    return {_norm(d.metadata["Name"]): d.version.split("+")[0] for d in md.distributions(path=paths)}


def main(argv: list[str]) -> int:
    lock, have = read_lock(argv[1] if len(argv) > 1 else "requirements.lock"), installed()
    rows = [(n, v, have.get(n, "missing")) for n, v in sorted(lock.items()) if have.get(n) != v]
    rows += [(n, "not locked", v) for n, v in sorted(have.items()) if n not in lock and n != "graspfactory"]
    for n, want, got in rows:
        print(f"  {n}: lock {want}, installed {got}")
    if not rows:
        print("  none: the installed set equals the lock")
    return 1 if rows else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

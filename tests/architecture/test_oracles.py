"""The oracles stay oracles: ``graspfactory.labelers.oracles`` (the slow, obviously-right implementations the fast
paths are checked against, ``docs/ARCHITECTURE.md``) is imported only by the tests and ``benchmarks/perf/``, and no
product function takes a ``reference=`` or ``previous=`` option."""

from __future__ import annotations

import ast
import sys

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
import layers as L  # noqa: E402

ORACLES = "graspfactory.labelers.oracles"
#: Packages of the repository's modules that may import the oracles (besides ``tests/``, which is not one).
ORACLE_USERS = ("graspfactory.benchmarks.perf",)
#: Keyword arguments that switch a product function to a reference path.
REFERENCE_SWITCHES = ("reference", "previous")


def _is_oracle_user(module: str) -> bool:
    return module == ORACLES or module.startswith(ORACLES + ".") or any(
        module == u or module.startswith(u + ".") for u in ORACLE_USERS)


def test_only_tests_and_perf_scripts_import_the_oracles() -> None:
    mods = L.modules()
    known = set(mods)
    bad = [f"{i.importer}:{i.line}" for m, p in mods.items() if not _is_oracle_user(m)
           for i in L.imports_of(m, p, known) if i.imported == ORACLES or i.imported.startswith(ORACLES + ".")]
    assert not bad, f"{ORACLES} imported by the product (only tests/ and benchmarks/perf/ may):\n" + "\n".join(bad)


def test_no_product_function_takes_a_reference_switch() -> None:
    bad = []
    for m, p in L.modules().items():
        if _is_oracle_user(m):
            continue
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                a = node.args
                names = {x.arg for x in (*a.posonlyargs, *a.args, *a.kwonlyargs)}
                bad += [f"{m}:{node.lineno} {node.name}({s}=...)" for s in REFERENCE_SWITCHES if s in names]
    assert not bad, "product functions with a reference-path switch (move the path to an oracles module):\n" + \
        "\n".join(bad)

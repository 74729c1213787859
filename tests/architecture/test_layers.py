"""Every import points down the layers of ``docs/ARCHITECTURE.md``; no import cycles; one install root."""

from __future__ import annotations

import re
import sys
import tomllib

import pytest

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
import layers as L  # noqa: E402


@pytest.fixture(scope="module")
def graph() -> dict[str, list[L.Import]]:
    mods = L.modules()
    known = set(mods)
    return {m: L.imports_of(m, p, known) for m, p in mods.items()}


def test_every_module_has_a_layer(graph: dict[str, list[L.Import]]) -> None:
    for m in graph:
        L.layer_of(m)  # raises naming the module


def test_imports_point_down(graph: dict[str, list[L.Import]]) -> None:
    bad = []
    for m, imps in graph.items():
        lm = L.layer_of(m)
        for imp in imps:
            li = L.layer_of(imp.imported)
            if li is None:  # the testing package
                if lm is not None and not any(m.startswith(u) for u in L.TESTING_USERS):
                    bad.append(f"{m}:{imp.line} imports the test fixtures {imp.imported}")
                continue
            if lm is not None and li > lm:
                where = " (inside a function)" if imp.in_function else ""
                bad.append(f"{m} [{L.LAYER_NAMES[lm]}]:{imp.line} imports {imp.imported} [{L.LAYER_NAMES[li]}]{where}")
            if lm is None and li > L.LAYER_NAMES.index("orchestration"):
                bad.append(f"{m} (testing):{imp.line} imports {imp.imported} [{L.LAYER_NAMES[li]}]")
    assert not bad, "upward imports:\n" + "\n".join(sorted(bad))


def test_no_import_cycles(graph: dict[str, list[L.Import]]) -> None:
    edges = {m: sorted({i.imported for i in imps if i.imported in graph and i.imported != m}) for m, imps in graph.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def strong(v: str) -> None:  # Tarjan, iterative enough for this tree's depth
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in edges:
        if v not in index:
            strong(v)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_checker_sees_function_body_imports(tmp_path) -> None:
    src = tmp_path / "mod.py"
    src.write_text("def f():\n    from graspfactory.models.base import MODELS\n    import graspfactory.labelers\n")
    found = L.imports_of("graspfactory.factory.store.x", src, {"graspfactory.models.base"})
    assert [(i.imported, i.in_function) for i in found] == [("graspfactory.models.base", True),
                                                           ("graspfactory.labelers", True)]
    assert L.layer_of("graspfactory.factory.store.x") < L.layer_of("graspfactory.models.base")


def test_pyproject_lists_every_package() -> None:
    """Every folder with an ``__init__.py`` is installed, under the one root ``graspfactory``, except the
    test fixtures and the perf scripts (:data:`layers.DEV_ONLY`), which are not the product."""
    cfg = tomllib.loads((L.ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    assert all(p.startswith("graspfactory.") for p in listed)
    assert cfg["package-dir"] == {v: k for k, v in L.FOLDERS.items()}
    want = {m for m, p in L.modules().items() if p.name == "__init__.py"
            and not any(m == d or m.startswith(d + ".") for d in L.DEV_ONLY)}
    assert want == listed, f"missing from pyproject: {sorted(want - listed)}; stale: {sorted(listed - want)}"


def test_no_generic_top_level_imports() -> None:
    """Library code imports graspfactory modules by their installed name only (``graspfactory.models``)."""
    pat = re.compile(r"^\s*(from|import)\s+(factory|labelers|models|benchmarks|reports)(\.|\s)", re.M)
    offenders = [str(p.relative_to(L.ROOT)) for p in L.modules().values() if pat.search(p.read_text())]
    offenders += [str(p.relative_to(L.ROOT)) for p in (L.ROOT / "tests").rglob("*.py") if pat.search(p.read_text())]
    assert not offenders, offenders


def test_no_product_module_imports_the_perf_scripts(graph: dict[str, list[L.Import]]) -> None:
    """``benchmarks/perf`` is not in the wheel, so nothing installed may import it."""
    perf = "graspfactory.benchmarks.perf"
    bad = [f"{m}:{i.line} imports {i.imported}" for m, imps in graph.items() for i in imps
           if (i.imported == perf or i.imported.startswith(perf + ".")) and not m.startswith(perf)]
    assert not bad, "product modules importing the perf scripts:\n" + "\n".join(sorted(bad))


def test_no_private_name_crosses_a_package() -> None:
    """A ``_name`` is private to its package: importing it from another package makes it a hidden public API."""
    import ast

    mods = L.modules()

    def package(name: str) -> str:  # a package is its own; a module belongs to its parent
        return name if name in mods and mods[name].name == "__init__.py" else name.rsplit(".", 1)[0]

    bad = []
    for m, p in mods.items():
        for node in ast.walk(ast.parse(p.read_text())):
            if not (isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("graspfactory.")):
                continue
            for a in node.names:
                if a.name.startswith("_") and not a.name.startswith("__") and package(node.module) != package(m):
                    bad.append(f"{m}:{node.lineno} imports {a.name} from {node.module}")
    assert not bad, "private names imported across packages:\n" + "\n".join(sorted(bad))

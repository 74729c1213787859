"""The layers of graspfactory and the rule that every import points down them.

This module is the single source of the layer table that ``docs/ARCHITECTURE.md`` describes; the tests
in ``test_layers.py`` parse every module of the package (imports inside functions included) and fail on
an import that points up the table, on an import of the testing package from the library, and on any
import cycle between modules.
"""

from __future__ import annotations

import ast
import pathlib
from dataclasses import dataclass

ROOT = pathlib.Path(__file__).resolve().parents[2]
PACKAGE = "graspfactory"
#: repository folder -> installed package name (pyproject's package-dir mapping)
FOLDERS = {"factory": "graspfactory.factory", "labelers": "graspfactory.labelers", "models": "graspfactory.models",
           "benchmarks": "graspfactory.benchmarks", "reports": "graspfactory.reports"}

#: Bottom-up. A module belongs to the layer of the longest prefix that matches its name; a module may import
#: modules of its own layer or of any layer below it, never above.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("contracts", ("graspfactory.factory.core",)),
    ("world", ("graspfactory.factory.assets", "graspfactory.factory.scene", "graspfactory.factory.camera",
               "graspfactory.factory.render", "graspfactory.factory.fusion", "graspfactory.factory.store")),
    ("labelers", ("graspfactory.labelers",)),
    ("models", ("graspfactory.models",)),
    ("orchestration", ("graspfactory.factory.spec", "graspfactory.factory.executors", "graspfactory.factory.pipeline",
                       "graspfactory.factory.converters")),
    ("benchmarks", ("graspfactory.benchmarks",)),
    ("reports", ("graspfactory.reports",)),
    ("cli", ("graspfactory.factory.cli", "graspfactory.factory.__main__")),
)
#: Modules named ``cli`` (``graspfactory.models.cli``, ``graspfactory.factory.converters.cli``, ...) hold the
#: sub-commands of their package and belong to the CLI layer wherever they sit.
CLI_MODULE_NAME = "cli"
#: Shared test fixtures: may import anything up to orchestration; only tests and ``benchmarks.perf`` import it.
TESTING = "graspfactory.factory.testing"
TESTING_USERS = ("graspfactory.benchmarks.perf",)
#: Packages that are not the product: importable from a checkout (the editable install maps the folders), left out
#: of the wheel, imported by no product module (``test_layers.py``, ``test_packaging.py``).
DEV_ONLY = (TESTING, "graspfactory.benchmarks.perf")
LAYER_NAMES = tuple(name for name, _ in LAYERS)
#: The ``__init__`` of each repository folder sits in the layer of what it re-exports.
ROOT_PACKAGES = {"graspfactory.factory": "contracts", "graspfactory.labelers": "labelers",
                 "graspfactory.models": "models", "graspfactory.benchmarks": "benchmarks",
                 "graspfactory.reports": "reports"}


@dataclass(frozen=True)
class Import:
    importer: str
    imported: str
    line: int
    in_function: bool


def module_name(path: pathlib.Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    parts[0] = FOLDERS[parts[0]]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, pathlib.Path]:
    out = {}
    for folder in FOLDERS:
        for p in sorted((ROOT / folder).rglob("*.py")):
            out[module_name(p)] = p
    return out


def _resolve_relative(importer: str, is_pkg: bool, level: int, module: str | None) -> str:
    base = importer.split(".") if is_pkg else importer.split(".")[:-1]
    base = base[: len(base) - (level - 1)] if level > 1 else base
    return ".".join(base + ([module] if module else []))


def imports_of(name: str, path: pathlib.Path, known: set[str]) -> list[Import]:
    """Every import of a graspfactory module in ``path`` (function bodies and ``TYPE_CHECKING`` blocks included).
    ``from pkg import name`` counts as importing ``pkg.name`` when that is a module, else ``pkg``."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    found: list[Import] = []

    def visit(node: ast.AST, in_fn: bool) -> None:
        for child in ast.iter_child_nodes(node):
            fn = in_fn or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                for a in child.names:
                    if a.name.split(".")[0] == PACKAGE:
                        found.append(Import(name, a.name, child.lineno, fn))
            elif isinstance(child, ast.ImportFrom):
                mod = child.module if child.level == 0 else _resolve_relative(name, is_pkg, child.level, child.module)
                if mod and mod.split(".")[0] == PACKAGE:
                    for a in child.names:
                        sub = f"{mod}.{a.name}"
                        found.append(Import(name, sub if sub in known else mod, child.lineno, fn))
            visit(child, fn)

    visit(tree, False)
    return found


def layer_of(module: str) -> int | None:
    """Index into :data:`LAYERS` (``None`` for the testing package)."""
    if module == TESTING or module.startswith(TESTING + "."):
        return None
    if module in ROOT_PACKAGES:
        return LAYER_NAMES.index(ROOT_PACKAGES[module])
    if module.rsplit(".", 1)[-1] == CLI_MODULE_NAME:
        return len(LAYERS) - 1
    best, best_len = None, -1
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best_len:
                best, best_len = i, len(p)
    if best is None:
        raise LookupError(f"{module} is in no layer of tests/architecture/layers.py; add it to LAYERS")
    return best

"""Rooms of a readable size: no module over :data:`MAX_MODULE_LINES`, no function over :data:`MAX_FUNCTION_LINES`,
and no function that imports inside its body a module its file already imports at the top.

A module or function may stay over a limit only when it is listed below with the reason; a listed entry that has
come back under the limit fails too, so the list only ever shrinks (``docs/ARCHITECTURE.md``, "Sizes").
"""

from __future__ import annotations

import ast
import sys

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
import layers as L  # noqa: E402

MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80

#: module name -> why it may stay longer than MAX_MODULE_LINES
MODULE_ALLOW: dict[str, str] = {}
#: "module.qualname" -> why it may stay longer than MAX_FUNCTION_LINES
FUNCTION_ALLOW: dict[str, str] = {}


def _functions(tree: ast.AST, prefix: str = "") -> list[tuple[str, ast.FunctionDef | ast.AsyncFunctionDef]]:
    out = []
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            out.append((prefix + node.name, node))
            out.extend(_functions(node, prefix + node.name + "."))
        elif isinstance(node, ast.ClassDef):
            out.extend(_functions(node, prefix + node.name + "."))
    return out


def _lines(node: ast.AST) -> int:
    return node.end_lineno - node.lineno + 1  # type: ignore[attr-defined]


def _is_type_checking(node: ast.AST) -> bool:
    t = node.test if isinstance(node, ast.If) else None
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _top_modules(tree: ast.Module) -> set[tuple[str, int]]:
    """(module, level) of every import that runs at module level (try/except and plain ``if`` blocks included,
    ``TYPE_CHECKING`` blocks not: a function may import at run time what the module names only for typing)."""
    out: set[tuple[str, int]] = set()
    stack: list[ast.AST] = list(tree.body)
    while stack:
        node = stack.pop()
        if isinstance(node, ast.Import):
            out.update((a.name, 0) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            out.add((node.module or "", node.level))
        elif isinstance(node, (ast.If, ast.Try)) and not _is_type_checking(node):
            stack.extend(ast.iter_child_nodes(node))
    return out


def _inner_imports(fn: ast.AST) -> list[tuple[int, tuple[str, int]]]:
    out = []
    for node in ast.walk(fn):
        if isinstance(node, ast.Import):
            out.extend((node.lineno, (a.name, 0)) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            out.append((node.lineno, (node.module or "", node.level)))
    return out


def _parsed() -> dict[str, tuple[str, ast.Module]]:
    return {m: (p.read_text(), ast.parse(p.read_text(), str(p))) for m, p in L.modules().items()}


def test_modules_are_short() -> None:
    over, healed = [], []
    for m, (src, _) in _parsed().items():
        n = src.count("\n")
        if n > MAX_MODULE_LINES and m not in MODULE_ALLOW:
            over.append(f"{m}: {n} lines")
        if n <= MAX_MODULE_LINES and m in MODULE_ALLOW:
            healed.append(m)
    assert not over, f"modules over {MAX_MODULE_LINES} lines (split them by job):\n" + "\n".join(sorted(over))
    assert not healed, f"back under the limit, remove from MODULE_ALLOW: {healed}"


def test_functions_are_short() -> None:
    over, healed, seen = [], [], set()
    for m, (_, tree) in _parsed().items():
        for qual, fn in _functions(tree):
            key = f"{m}.{qual}"
            seen.add(key)
            n = _lines(fn)
            if n > MAX_FUNCTION_LINES and key not in FUNCTION_ALLOW:
                over.append(f"{key}: {n} lines")
            if n <= MAX_FUNCTION_LINES and key in FUNCTION_ALLOW:
                healed.append(key)
    assert not over, f"functions over {MAX_FUNCTION_LINES} lines:\n" + "\n".join(sorted(over))
    assert not healed, f"back under the limit, remove from FUNCTION_ALLOW: {healed}"
    assert not set(FUNCTION_ALLOW) - seen, f"FUNCTION_ALLOW names functions that are gone: {set(FUNCTION_ALLOW) - seen}"


def test_no_function_reimports_what_its_module_imports() -> None:
    again = []
    for m, (_, tree) in _parsed().items():
        top = _top_modules(tree)
        for qual, fn in _functions(tree):
            if "." in qual and qual.rsplit(".", 1)[0] in {q for q, _ in _functions(tree)}:
                continue  # nested functions are walked with their parent
            for line, imp in _inner_imports(fn):
                if imp in top:
                    again.append(f"{m}:{line} {qual} imports {'.' * imp[1]}{imp[0]} again")
    assert not again, "function-level imports of a module the file imports at the top:\n" + "\n".join(sorted(again))

"""The converters' error type and checked input/output: array checks, npz / npy readers, id ranges, file-safe
names and the atomic output folder. Every reader raises :class:`ConversionError` naming the file and the field."""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import uuid
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


class ConversionError(ValueError):
    """Bad converter input. ``str(e)`` is one line: ``<file>: <field>: <problem>``.

    Attributes: ``file`` (str), ``field`` (str, the key / column / HDF5 path; "" when the file itself
    is the problem), ``problem`` (str).
    """

    def __init__(self, file: str | os.PathLike[str], field: str, problem: str) -> None:
        self.file, self.field, self.problem = str(file), field, problem
        super().__init__(f"{self.file}: {field}: {problem}" if field else f"{self.file}: {problem}")


def check_array(file: str | os.PathLike[str], field: str, value: ArrayLike, *, shape: tuple[int | None, ...] | None = None,
                kind: str | None = None, finite: bool = False) -> np.ndarray:
    """Return ``value`` as an array after checking its shape (None = any size) and dtype kind ('f', 'i', 'b', 'U', 'S', 'n' = number)."""
    arr = np.asarray(value)
    if shape is not None:
        if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape, strict=True)):
            want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
            raise ConversionError(file, field, f"expected shape {want}, got {arr.shape}")
    if kind is not None:
        k = arr.dtype.kind
        ok = (k in "fiub") if kind == "n" else (k in "iu" if kind == "i" else (k in "US" if kind in "US" else k == kind))
        if not ok:
            raise ConversionError(file, field, f"expected dtype kind {kind!r}, got {arr.dtype}")
    if finite and arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise ConversionError(file, field, "contains NaN or inf")
    return arr


def npz_field(path: Path, data: Mapping[str, Any], key: str, **kw: Any) -> np.ndarray:
    """``data[key]`` of an opened npz (``np.load(..., allow_pickle=False)``) with :func:`check_array`."""
    try:
        value = data[key]
    except KeyError:
        raise ConversionError(path, key, f"missing (keys present: {sorted(data.keys())})") from None
    except ValueError as e:  # object arrays refused without pickle
        raise ConversionError(path, key, f"unreadable without pickle: {e}") from None
    except Exception as e:  # zlib / zipfile errors on a truncated member
        raise ConversionError(path, key, f"unreadable ({type(e).__name__}: {e})") from None
    return check_array(path, key, value, **kw)


def open_npz(path: Path) -> Any:
    """``np.load(path, allow_pickle=False)`` raising ConversionError for missing / truncated files."""
    if not path.is_file():
        raise ConversionError(path, "", "file not found")
    try:
        return np.load(path, allow_pickle=False)
    except Exception as e:
        raise ConversionError(path, "", f"not a readable npz ({type(e).__name__}: {e})") from None


def load_npy(path: Path, **kw: Any) -> np.ndarray:
    if not path.is_file():
        raise ConversionError(path, "", "file not found")
    try:
        arr = np.load(path, allow_pickle=False)
    except Exception as e:
        raise ConversionError(path, "", f"not a readable .npy ({type(e).__name__}: {e})") from None
    return check_array(path, "<array>", arr, **kw)


def parse_range(text: str | None, what: str = "range") -> list[int] | None:
    """``"100-129"`` / ``"3"`` / ``"0-3,7,9-10"`` → sorted unique ints; None stays None."""
    if text is None:
        return None
    out: set[int] = set()
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise ValueError(f"{what}: cannot parse {text!r}; expected forms 3, 0-9, 0-3,7")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) else lo
        if hi < lo:
            raise ValueError(f"{what}: {part!r} is descending")
        out.update(range(lo, hi + 1))
    return sorted(out)


def safe_name(text: str) -> str:
    """A file-name fragment: letters, digits, '-' and '.' only (no '_', which ACRONYM uses as separator)."""
    return re.sub(r"[^A-Za-z0-9.\-]+", "-", text).strip("-") or "object"


@contextlib.contextmanager
def atomic_dir(out: Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling folder ``<out>.tmp-<hex>``; on success rename it to ``out``.

    On any exception the temporary folder is removed and ``out`` is untouched. With ``overwrite`` an existing
    ``out`` is replaced only after the new output is complete; without it an existing non-empty ``out``
    raises FileExistsError before anything is written.
    """
    out = Path(out)
    if out.exists() and not overwrite and (out.is_file() or any(out.iterdir())):
        raise FileExistsError(f"{out}: exists; pass overwrite (--overwrite) to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f"{out.name}.tmp-{uuid.uuid4().hex[:8]}")
    tmp.mkdir()
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out.exists():
        old = out.with_name(f"{out.name}.old-{uuid.uuid4().hex[:8]}")
        out.rename(old)
    tmp.rename(out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True) if old.is_dir() else old.unlink()

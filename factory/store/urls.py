"""Dataset locations: local paths or fsspec URLs (``memory://``, ``s3://`` with s3fs installed, ...).

Commit protocol (documented in ``docs/DATASET.md``): a shard's objects are written first, then its small
JSON commit marker ``manifest/<name>.json`` — a single PUT, atomic on every object store — is written last.
The marker is what makes a shard exist: readers list the markers, never the shard folders, so a half-written
shard is invisible and a rerun (resume) deletes and rewrites it.

* Local file systems: the shard is written under ``_tmp/`` and renamed to ``shards/<name>`` (atomic), then
  the marker is written (temp file + ``os.replace``).
* Object stores (``s3://``, ``gs://``, ``memory://``, ...): there is no directory rename (fsspec's ``mv`` is a
  copy of every object plus a delete, neither atomic nor reliable against eventually listed keys), so the
  shard is written in place at ``shards/<name>`` (after deleting any uncommitted leftover) and the marker
  follows. Listings are never trusted from fsspec's directory cache: every ``exists``/``ls`` on an object
  store invalidates it first, so a resume sees objects written by other processes.
"""

from __future__ import annotations

import json
import posixpath
import uuid
from dataclasses import dataclass
from typing import Any

import fsspec
from fsspec.implementations.local import LocalFileSystem


@dataclass(frozen=True)
class Location:
    """A file system and a root path on it."""

    fs: fsspec.AbstractFileSystem
    root: str

    @classmethod
    def from_url(cls, url: str, **storage_options: Any) -> Location:
        fs, path = fsspec.core.url_to_fs(str(url), **storage_options)
        return cls(fs, path.rstrip("/") or "/")

    @property
    def is_local(self) -> bool:
        return isinstance(self.fs, LocalFileSystem)

    @property
    def has_rename(self) -> bool:
        """Whether folders can be renamed atomically (local file systems only)."""
        return self.is_local

    def _fresh(self, p: str) -> None:
        """Forget fsspec's cached listing of ``p`` and its parents (object stores): other processes write too."""
        if not self.is_local:
            try:
                self.fs.invalidate_cache(p)
            except Exception:  # noqa: BLE001 - a file system without a cache
                pass

    def path(self, *parts: str) -> str:
        return posixpath.join(self.root, *parts) if parts else self.root

    def url(self, *parts: str) -> str:
        """A URL zarr can open for a path under the root (plain path when local)."""
        p = self.path(*parts)
        return p if self.is_local else self.fs.unstrip_protocol(p)

    def exists(self, *parts: str) -> bool:
        p = self.path(*parts)
        self._fresh(p)
        return bool(self.fs.exists(p))

    def rm(self, *parts: str) -> None:
        p = self.path(*parts)
        self._fresh(p)
        if self.fs.exists(p):
            self.fs.rm(p, recursive=True)
        self._fresh(p)

    def ls_names(self, *parts: str) -> list[str]:
        p = self.path(*parts)
        self._fresh(p)
        if not self.fs.exists(p):
            return []
        names = {posixpath.basename(e.rstrip("/")) for e in self.fs.ls(p, detail=False)}
        return sorted(names - {""})

    def move(self, src: str, dst: str) -> None:
        """Rename a folder (relative paths), atomically. Only where :attr:`has_rename` (local file systems):
        object stores have no rename; their writers write in place and commit with a marker (module doc)."""
        if not self.has_rename:
            raise NotImplementedError(f"{self.url()}: object stores have no folder rename; write in place, marker last")
        import os
        os.replace(self.path(src), self.path(dst))

    def read_json(self, *parts: str) -> Any:
        with self.fs.open(self.path(*parts), "rb") as f:
            return json.loads(f.read().decode("utf-8"))

    def write_json_atomic(self, obj: Any, *parts: str) -> None:
        """Write JSON so that readers see the old state or the whole new file, never a part."""
        data = json.dumps(obj, indent=1, sort_keys=True, allow_nan=True).encode("utf-8")
        final = self.path(*parts)
        parent = posixpath.dirname(final)
        if self.is_local:
            import os
            os.makedirs(parent, exist_ok=True)
            tmp = posixpath.join(parent, f".{posixpath.basename(final)}.{uuid.uuid4().hex}.tmp")
            with open(tmp, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, final)
        else:  # one PUT: atomic on object stores
            self.fs.makedirs(parent, exist_ok=True)
            self.fs.pipe_file(final, data)
            self._fresh(final)

    def du(self, *parts: str) -> int:
        p = self.path(*parts)
        self._fresh(p)
        if not self.fs.exists(p):
            return 0
        return int(self.fs.du(p, total=True))

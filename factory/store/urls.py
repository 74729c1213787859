"""Dataset locations: local paths or fsspec URLs (``memory://``, ``s3://`` with s3fs installed, ...).

Commit protocol (documented in ``docs/DATASET.md``): a shard is written under ``_tmp/``, moved to
``shards/<name>`` and then committed by writing its small JSON marker ``manifest/<name>.json``.
On a local file system the move is an atomic ``rename``; on object stores a "move" is a copy
plus delete and not atomic, which is why the marker — a single object PUT, atomic on every
object store — is what makes a shard exist. Readers list the markers, never the shard folders,
so a half-copied shard is invisible and a rerun rewrites it.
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

    fs: Any
    root: str

    @classmethod
    def from_url(cls, url: str, **storage_options: Any) -> Location:
        fs, path = fsspec.core.url_to_fs(str(url), **storage_options)
        return cls(fs, path.rstrip("/") or "/")

    @property
    def is_local(self) -> bool:
        return isinstance(self.fs, LocalFileSystem)

    def path(self, *parts: str) -> str:
        return posixpath.join(self.root, *parts) if parts else self.root

    def url(self, *parts: str) -> str:
        """A URL zarr can open for a path under the root (plain path when local)."""
        p = self.path(*parts)
        return p if self.is_local else self.fs.unstrip_protocol(p)

    def exists(self, *parts: str) -> bool:
        return bool(self.fs.exists(self.path(*parts)))

    def rm(self, *parts: str) -> None:
        p = self.path(*parts)
        if self.fs.exists(p):
            self.fs.rm(p, recursive=True)

    def ls_names(self, *parts: str) -> list[str]:
        p = self.path(*parts)
        if not self.fs.exists(p):
            return []
        return sorted(posixpath.basename(e.rstrip("/")) for e in self.fs.ls(p, detail=False))

    def move(self, src: str, dst: str) -> None:
        """Move a folder (relative paths). Atomic rename when local."""
        if self.is_local:
            import os
            os.replace(self.path(src), self.path(dst))
        else:
            self.fs.mv(self.path(src), self.path(dst), recursive=True)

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

    def du(self, *parts: str) -> int:
        p = self.path(*parts)
        if not self.fs.exists(p):
            return 0
        return int(self.fs.du(p, total=True))

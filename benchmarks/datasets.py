"""The matrix's datasets: generated on demand through the factory and cached by spec hash and scene count, or existing ones.

A generated dataset lives at ``<cache>/datasets/<spec name>-<spec hash[:16]>-n<scenes>.zarr`` (the hash of the resolved
scene spec: the spec file with the matrix's overrides, scene count and object split), so two matrices that
name the same data share it, and a half-generated one resumes (``generate`` skips committed shards). The cache
is ``--cache`` or ``$XDG_CACHE_HOME/graspfactory`` or ``~/.cache/graspfactory``.
"""

from __future__ import annotations

import logging
import os
import pathlib
from typing import TYPE_CHECKING

from graspfactory.benchmarks.matrix import DataPart

if TYPE_CHECKING:
    from graspfactory.factory.executors import Executor
    from graspfactory.factory.spec.schema import SceneSpec

log = logging.getLogger(__name__)


def default_cache_dir() -> pathlib.Path:
    """``$XDG_CACHE_HOME/graspfactory``, else ``~/.cache/graspfactory``."""
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (pathlib.Path(xdg) if xdg else pathlib.Path.home() / ".cache") / "graspfactory"


def load_part_spec(part: DataPart) -> SceneSpec | None:
    """The resolved ``SceneSpec`` of a generated part; for an existing dataset, the spec stored with it (or None
    when it cannot be rebuilt here, e.g. imported data whose meshes are elsewhere)."""
    from graspfactory.factory.spec.loader import load_spec

    if part.spec:
        return load_spec(part.spec, part.spec_overrides())
    try:
        from graspfactory.factory.spec.schema import SceneSpec
        from graspfactory.factory.store import open_dataset
        return SceneSpec.from_dict(open_dataset(part.path).spec_dict)
    except Exception as e:  # noqa: BLE001 - imported data need not carry a rebuildable spec
        log.info("dataset %s: no rebuildable scene spec (%s)", part.path, e)
        return None


def part_url(part: DataPart, cache: str | os.PathLike[str]) -> str:
    """Where the part's data is: the existing path/URL, or its cache location."""
    if part.path:
        return part.path
    name = pathlib.Path(part.spec or "spec").stem
    return str(pathlib.Path(cache) / "datasets" / f"{name}-{part.key}.zarr")


def is_complete(url: str) -> bool:
    """Every planned shard of the dataset at ``url`` is committed (absent or half-made: False)."""
    from graspfactory.factory.store import open_dataset
    try:
        ds = open_dataset(url)
    except Exception:  # noqa: BLE001 - absent or half-created: not complete
        return False
    return ds.num_shards_planned > 0 and len(ds.entries) == ds.num_shards_planned


def ensure_part(part: DataPart, cache: str | os.PathLike[str], *, executor: Executor | None = None, progress: bool = False) -> str:
    """The URL of the part's data, generating it (resumably) into the cache when it is not there yet."""
    url = part_url(part, cache)
    if part.path:
        return url
    if is_complete(url):
        return url
    from graspfactory.factory.pipeline import generate

    spec = load_part_spec(part)
    if spec.content_hash() != part.spec_hash:
        raise ValueError(f"scene spec {part.spec} changed since the matrix was read (hash {spec.content_hash()[:12]}"
                         f", matrix has {part.spec_hash[:12]}); rerun the bench command")
    pathlib.Path(url).parent.mkdir(parents=True, exist_ok=True)
    log.info("generating %d scenes of %s (split %s) into %s", part.scenes, part.spec, part.split, url)
    generate(spec, url, executor=executor, progress=progress, command=["graspfactory", "bench"])
    return url

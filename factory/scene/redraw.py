"""Re-drawing a scene whose simulation blew up: deterministic sub-streams, notes, counts.

A build that raises :class:`~factory.scene.settle.SimulationBlowUp` is not retried with the same draws: the layout
runs again on the generator :func:`redraw_rng` ``(rng, n)`` (n = 1, 2, …), a child of the scene's own seed sequence
that does not depend on how many numbers the failed draw consumed — the same sub-stream on every run and any number
of workers. An object that blows up in two draws is taken out of the scene. Each re-draw is one note in
``SceneState.removed`` that starts with :data:`REDRAW_PREFIX` and names the stage and the object::

    re-drawn [pile.drop] candidate 2 (pybullet/random_urdfs/008): 6.7 m/s > bound 6.6 m/s at step 350; sub-stream 1

:func:`count_redraws` turns notes into counts by stage and by object (what ``generate`` reports).
"""

from __future__ import annotations

import dataclasses
import re
import zlib
from collections import Counter
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from graspfactory.factory.core.payloads import ObjectAsset, SceneState
from graspfactory.factory.scene.settle import SceneBuildError, SimulationBlowUp

__all__ = ["REDRAW_PREFIX", "REDRAW_KEY", "redraw_rng", "build_with_redraws", "parse_redraw", "count_redraws"]

REDRAW_PREFIX = "re-drawn"
#: the spawn-key word of re-draw sub-streams (numpy's own spawn() children use small counters, never this)
REDRAW_KEY = zlib.crc32(b"graspfactory.scene.redraw")
_NOTE = re.compile(r"^re-drawn \[(?P<stage>[^\]]+)\] candidate (?P<k>-?\d+) \((?P<asset>[^)]*)\)")


def redraw_rng(rng: np.random.Generator, n: int) -> np.random.Generator:
    """The ``n``-th re-draw sub-stream (n >= 1) of ``rng``: seed sequence (entropy of ``rng``'s, spawn key +
    (REDRAW_KEY, n)). Depends only on the seed sequence ``rng`` was made from, not on its state."""
    ss = getattr(rng.bit_generator, "seed_seq", None)
    if not isinstance(ss, np.random.SeedSequence):  # pragma: no cover - every project generator has one
        raise ValueError("redraw_rng needs a generator made from a numpy SeedSequence (factory.core.rng)")
    child = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, REDRAW_KEY, int(n)),
                                   pool_size=ss.pool_size)
    return np.random.default_rng(child)


def _note(e: SimulationBlowUp, k: int, n: int, action: str) -> str:
    return (f"{REDRAW_PREFIX} [{e.stage}] candidate {k} ({e.asset_id}): {e.speed:.3g} m/s > bound {e.bound:.3g} m/s "
            f"at step {e.step}; {action}sub-stream {n}")


def build_with_redraws(build: Callable[[Sequence[ObjectAsset], np.random.Generator], SceneState],
                       assets: Sequence[ObjectAsset], rng: np.random.Generator, redraws: int,
                       key: str = "layout.settle") -> SceneState:
    """``build(assets, rng)``, re-drawn from :func:`redraw_rng` sub-streams after a blow-up, at most ``redraws``
    times; an object that blew up twice is removed before the next draw. The re-draw notes come first in the
    returned ``SceneState.removed`` (their candidate numbers index ``assets``; the layout's own notes index the
    objects it was given). Raises :class:`SceneBuildError` listing every blow-up when no draw held."""
    assets = tuple(assets)
    keep = list(range(len(assets)))
    blamed: Counter[int] = Counter()
    notes: list[str] = []
    r = rng
    for n in range(int(redraws) + 1):
        try:
            state = build(tuple(assets[k] for k in keep), r)
        except SimulationBlowUp as e:
            k = keep[e.candidate] if 0 <= e.candidate < len(keep) else e.candidate
            blamed[k] += 1
            action = ""
            if blamed[k] >= 2 and len(keep) > 1 and k in keep:
                keep.remove(k)
                action = "removed from the scene (it blew up in 2 draws), the rest drawn again from "
            else:
                action = "drawn again from "
            notes.append(_note(e, k, n + 1, action))
            r = redraw_rng(rng, n + 1)
            continue
        return dataclasses.replace(state, removed=(*notes, *state.removed))
    raise SceneBuildError(f"the simulation blew up in {int(redraws) + 1} draws ({'; '.join(notes)}): raise "
                          f"{key}.redraws, check these objects (objects.sources) or set {key}.max_speed")


def parse_redraw(note: str) -> tuple[str, str] | None:
    """(stage, asset id) of a re-draw note, None for any other note."""
    m = _NOTE.match(note)
    return (m.group("stage"), m.group("asset")) if m else None


def count_redraws(notes: Iterable[str]) -> dict[str, dict[str, int]]:
    """``{"by_stage": {stage: n}, "by_object": {asset id: n}}`` over re-draw notes (other notes ignored)."""
    by_stage: Counter[str] = Counter()
    by_object: Counter[str] = Counter()
    for n in notes:
        p = parse_redraw(n)
        if p is not None:
            by_stage[p[0]] += 1
            by_object[p[1]] += 1
    return {"by_stage": dict(sorted(by_stage.items())), "by_object": dict(sorted(by_object.items()))}

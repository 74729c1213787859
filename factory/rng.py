"""Seeding. There is no global RNG anywhere in graspfactory: every stochastic function takes a
``numpy.random.Generator``. The pipeline derives one generator per scene from the spec seed and
the scene index, so any scene can be regenerated alone and the worker count never matters."""

from __future__ import annotations

import numpy as np

#: Stream tags keep independent consumers (scene building, rendering noise, labelling) from
#: sharing random draws: changing how many numbers one stage draws never shifts another stage.
STREAMS = ("scene", "render", "label", "split", "train", "eval")


def scene_seed_sequence(seed: int, scene_index: int) -> np.random.SeedSequence:
    """The seed sequence of scene ``scene_index`` of a dataset seeded with ``seed``."""
    if seed < 0 or scene_index < 0:
        raise ValueError(f"seed and scene index must be >= 0, got seed={seed}, scene_index={scene_index}")
    return np.random.SeedSequence(entropy=int(seed), spawn_key=(int(scene_index),))


def scene_rng(seed: int, scene_index: int, stream: str) -> np.random.Generator:
    """Generator for one stage (``stream`` in :data:`STREAMS`) of one scene."""
    if stream not in STREAMS:
        raise ValueError(f"unknown rng stream {stream!r}; known: {', '.join(STREAMS)}")
    ss = scene_seed_sequence(seed, scene_index)
    child = np.random.SeedSequence(entropy=ss.entropy, spawn_key=ss.spawn_key + (STREAMS.index(stream),))
    return np.random.default_rng(child)


def as_rng(seed: int | np.random.Generator) -> np.random.Generator:
    """Accept an int seed or a Generator at public entry points (never ``None``)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return np.random.default_rng(int(seed))
    raise TypeError(f"expected an int seed or numpy.random.Generator, got {type(seed).__name__}")

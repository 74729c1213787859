"""Seeding. There is no global RNG anywhere in graspfactory: every stochastic function takes a
``numpy.random.Generator``. The pipeline derives one generator per scene from the spec seed and
the scene index, so any scene can be regenerated alone and the worker count never matters.

Every consumer draws from its own named stream (:data:`STREAMS`):

* :func:`scene_rng(seed, scene_index, stream) <scene_rng>` — one stage of one scene of a dataset
  (``SeedSequence`` spawn key ``(scene_index, stream index)``, two words);
* :func:`stream_rng(seed, stream, *keys) <stream_rng>` — a consumer of a training or evaluation run
  seeded by the run seed: ``"batch_order"`` (key: epoch), ``"train"`` (augmentation of one sample:
  epoch, sample), ``"eval"`` (evaluation-time sampling: epoch, sample), ``"init"`` (initial weights),
  ``"dropout"`` (torch's generator before a step: step), ``"pairs"`` (the negatives a class-balanced
  (scene, grasp) sampler keeps: no key). Its spawn key is ``(RUN_KEY, stream index,
  number of keys, *keys)``: at least three words (never a scene's two-word key) and self-delimiting,
  so two different ``(stream, keys)`` never share a sequence.
"""

from __future__ import annotations

import numpy as np

#: Stream tags keep independent consumers (scene building, rendering noise, labelling) from
#: sharing random draws: changing how many numbers one stage draws never shifts another stage.
#: New streams are appended (the index of a stream is part of its seed: never reorder).
STREAMS = ("scene", "render", "label", "split", "train", "eval", "batch_order", "init", "dropout", "fuse", "pairs")


def _stream_index(stream: str) -> int:
    if stream not in STREAMS:
        raise ValueError(f"unknown rng stream {stream!r}; known: {', '.join(STREAMS)}")
    return STREAMS.index(stream)


def scene_seed_sequence(seed: int, scene_index: int) -> np.random.SeedSequence:
    """The seed sequence of scene ``scene_index`` of a dataset seeded with ``seed``."""
    if seed < 0 or scene_index < 0:
        raise ValueError(f"seed and scene index must be >= 0, got seed={seed}, scene_index={scene_index}")
    return np.random.SeedSequence(entropy=int(seed), spawn_key=(int(scene_index),))


def scene_rng(seed: int, scene_index: int, stream: str) -> np.random.Generator:
    """Generator for one stage (``stream`` in :data:`STREAMS`) of one scene."""
    k = _stream_index(stream)
    ss = scene_seed_sequence(seed, scene_index)
    child = np.random.SeedSequence(entropy=ss.entropy, spawn_key=ss.spawn_key + (k,))
    return np.random.default_rng(child)


#: First word of the spawn key of every :func:`stream_rng` sequence.
RUN_KEY = 0


def stream_seed_sequence(seed: int, stream: str, *keys: int) -> np.random.SeedSequence:
    """The seed sequence of consumer ``stream`` (in :data:`STREAMS`) of a run seeded with ``seed``,
    at ``keys`` (e.g. epoch, sample index): spawn key ``(RUN_KEY, stream index, len(keys), *keys)``."""
    k = _stream_index(stream)
    if seed < 0 or any(int(x) < 0 for x in keys):
        raise ValueError(f"seed and stream keys must be >= 0, got seed={seed}, keys={keys}")
    return np.random.SeedSequence(entropy=int(seed), spawn_key=(RUN_KEY, k, len(keys), *(int(x) for x in keys)))


def stream_rng(seed: int, stream: str, *keys: int) -> np.random.Generator:
    """Generator of consumer ``stream`` at ``keys`` (see :func:`stream_seed_sequence`)."""
    return np.random.default_rng(stream_seed_sequence(seed, stream, *keys))


def stream_seed(seed: int, stream: str, *keys: int) -> int:
    """A 32-bit integer seed of consumer ``stream`` at ``keys``, for libraries seeded by an int
    (``torch.manual_seed``)."""
    return int(stream_seed_sequence(seed, stream, *keys).generate_state(1)[0])


def as_rng(seed: int | np.random.Generator) -> np.random.Generator:
    """Accept an int seed or a Generator at public entry points (never ``None``)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return np.random.default_rng(int(seed))
    raise TypeError(f"expected an int seed or numpy.random.Generator, got {type(seed).__name__}")

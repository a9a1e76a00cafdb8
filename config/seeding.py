"""Seeded randomness only: one master seed, split into named, independent streams.

``rng(seed, "vehicle", 2, "measurement_noise")`` always returns a generator with the same
stream for the same names, whatever else the run draws, and a different one for different names.
Names are hashed with a stable hash (not Python's salted ``hash``).

Common random numbers: a stream's name never holds a scenario parameter, so the same seed in two
scenarios that differ only in their channel gives the same draws on every stream outside
:data:`CHANNEL_STREAMS` (plant, sensors, faults, ...). A sweep compares its cells paired by seed on
that basis (``auvfleet compare``; ``tests/test_sweep.py`` checks it on real runs). Randomness of the
link itself must live in a stream whose first name is in :data:`CHANNEL_STREAMS`.
"""
from __future__ import annotations

import hashlib

import numpy as np

CHANNEL_STREAMS = frozenset({"channel", "medium"})   # first names of the link's own streams


def _name_key(part: object) -> int:
    digest = hashlib.sha256(repr(part).encode()).digest()
    return int.from_bytes(digest[:4], "little")


def seed_sequence(seed: int, *names: object) -> np.random.SeedSequence:
    """The :class:`numpy.random.SeedSequence` of the stream named ``names`` under ``seed``."""
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.SeedSequence(entropy=int(seed), spawn_key=tuple(_name_key(n) for n in names))


def rng(seed: int, *names: object) -> np.random.Generator:
    """An independent :class:`numpy.random.Generator` for the stream ``names`` of run ``seed``."""
    return np.random.Generator(np.random.PCG64(seed_sequence(seed, *names)))

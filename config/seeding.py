"""Seeded randomness only: one master seed, split into named, independent streams.

``rng(seed, "vehicle", 2, "measurement_noise")`` always returns a generator with the same
stream for the same names, whatever else the run draws, and a different one for different names.
Names are hashed with a stable hash (not Python's salted ``hash``).
"""
from __future__ import annotations

import hashlib

import numpy as np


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

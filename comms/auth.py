"""Per-run message authentication: an HMAC-SHA256 tag keyed by a secret shared by one run.

The secret is made once per run by the launcher (:func:`new_secret`) and handed to the child
processes in an environment variable (:func:`secret_to_env` / :func:`secret_from_env`), never on
the command line (command lines are visible to every user through ``ps``). This is the one place in
the project where randomness is not seeded: the secret is a key, not a simulation input.
"""
from __future__ import annotations

import hashlib
import hmac
import os
from collections.abc import Mapping

SECRET_BYTES = 32
ENV_NAME = "AUVFLEET_SECRET"


def new_secret() -> bytes:
    """32 fresh random bytes from the operating system (``os.urandom``)."""
    return os.urandom(SECRET_BYTES)


def tag(key: bytes, data: bytes) -> bytes:
    """The 32-byte HMAC-SHA256 tag of ``data`` under ``key``."""
    if not isinstance(key, (bytes, bytearray)) or len(key) == 0:
        raise ValueError("HMAC key must be non-empty bytes")
    return hmac.new(bytes(key), bytes(data), hashlib.sha256).digest()


def verify(key: bytes, data: bytes, tag_: bytes) -> bool:
    """True iff ``tag_`` is the tag of ``data`` under ``key`` (constant-time comparison)."""
    if not isinstance(tag_, (bytes, bytearray)):
        return False
    return hmac.compare_digest(tag(key, data), bytes(tag_))


def secret_to_env(secret: bytes) -> str:
    """The secret as the hex string to put in the ``AUVFLEET_SECRET`` environment variable."""
    if not isinstance(secret, (bytes, bytearray)) or len(secret) == 0:
        raise ValueError("secret must be non-empty bytes")
    return bytes(secret).hex()


def secret_from_env(env: Mapping[str, str] = os.environ, name: str = ENV_NAME) -> bytes | None:
    """The secret from environment variable ``name``, or None when it is unset or empty.

    Raises ValueError when the variable is set but is not an even-length hex string.
    """
    value = env.get(name)
    if value is None or value.strip() == "":
        return None
    try:
        secret = bytes.fromhex(value.strip())
    except ValueError:
        raise ValueError(f"environment variable {name} is not a hex string") from None
    return secret

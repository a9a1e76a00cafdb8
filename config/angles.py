"""The one angle wrap of the project.

Every angle difference and every angle the code reports is wrapped by :func:`wrap_angle` to the
half-open interval (-pi, pi] (so +pi stays +pi and -pi becomes +pi). It takes a float or an
array and returns the same kind.
"""
from __future__ import annotations

import numpy as np


def wrap_angle(a):
    """``a`` (rad; float or array) wrapped to (-pi, pi]."""
    w = np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)
    return float(w) if np.ndim(w) == 0 and not isinstance(a, np.ndarray) else w

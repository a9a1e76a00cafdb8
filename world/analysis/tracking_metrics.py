"""Metrics of a vehicle's picture of its peers as a multi-target tracking problem (issue 20).

A vehicle's beliefs (modem-labelled peers and anonymous sonar tracks alike) are a set of points;
its true peers are another. Per logged sample of every observer:

- **OSPA** (Schuhmacher, Vo & Vo 2008) between the believed and the true peer positions, cut-off
  ``c`` and order ``p``: ``( (min_pi sum_i d_c(x_i, y_pi(i))^p + c^p |m - n|) / max(m, n) )^(1/p)``
  with ``d_c = min(d, c)``; 0 when both sets are empty;
- **assignment**: beliefs to true peers by ``scipy.optimize.linear_sum_assignment`` on distance,
  pairs farther than ``c`` unassigned; the **peer error** is the mean distance of the assigned pairs
  (whatever a belief's label), and an **identity swap** is a belief row whose assigned true peer
  changes from one vehicle to another between samples.
Sonar statistics come from the world's log of contacts with their truth labels (world/sonar.py):
peer detections, obstacle returns and false alarms per vehicle-minute.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

OSPA_C_M = 10.0      # cut-off: a third of the lattice cell (f = 30 m) in the shipped scenarios
OSPA_P = 2


def ospa(X: np.ndarray, Y: np.ndarray, c: float = OSPA_C_M, p: int = OSPA_P) -> float:
    """OSPA distance between point sets ``X`` (m, 2) and ``Y`` (n, 2)."""
    m, n = len(X), len(Y)
    if m == 0 and n == 0:
        return 0.0
    if m == 0 or n == 0:
        return float(c)
    D = np.minimum(np.linalg.norm(X[:, None, :] - Y[None, :, :], axis=-1), c) ** p
    r, k = linear_sum_assignment(D)
    return float(((D[r, k].sum() + c ** p * abs(m - n)) / max(m, n)) ** (1.0 / p))


def assign(X: np.ndarray, Y: np.ndarray, c: float = OSPA_C_M) -> list[tuple[int, int, float]]:
    """(belief row, true peer column, distance) of the assigned pairs closer than ``c``."""
    if len(X) == 0 or len(Y) == 0:
        return []
    D = np.linalg.norm(X[:, None, :] - Y[None, :, :], axis=-1)
    r, k = linear_sum_assignment(np.minimum(D, c))
    return [(int(i), int(j), float(D[i, j])) for i, j in zip(r, k) if D[i, j] < c]


def positions_by_time(series: dict) -> dict[float, dict[int, np.ndarray]]:
    """Sample time (rounded to 1 us) -> {vehicle id: true (x, y)} over every vehicle's logged samples."""
    at: dict[float, dict[int, np.ndarray]] = {}
    for vid, s in series.items():
        for t, x in zip(s.t, s.x):
            at.setdefault(round(float(t), 6), {})[vid] = x[6:8]
    return at


def tracking_stats(series: dict, c: float = OSPA_C_M) -> dict:
    """OSPA, assigned peer error and identity swaps over every observer's logged samples.

    ``series``: vehicle id -> metrics.VehicleSeries (true state ``x`` and the raw step rows with
    ``peers`` / ``peer_pos``); the true peers of an observer at a sample are the other vehicles
    logged at the same time."""
    at = positions_by_time(series)
    ospas, errs = [], []
    swaps = 0
    for vid, s in series.items():
        last: dict[int, int] = {}
        for t, row in zip(s.t, s.rows):
            truth = {j: p for j, p in at.get(round(float(t), 6), {}).items() if j != vid}
            cols = sorted(truth)
            Y = np.array([truth[j] for j in cols]).reshape(-1, 2)
            ids = list(row.get("peers") or ())
            X = np.asarray(row.get("peer_pos") or np.zeros((0, 2)), float).reshape(-1, 2)[:, :2]
            ospas.append(ospa(X, Y, c))
            for i, j, d in assign(X, Y, c):
                errs.append(d)
                bid, tj = ids[i], cols[j]
                if bid in last and last[bid] != tj:
                    swaps += 1
                last[bid] = tj
    return {"ospa_mean_m": float(np.mean(ospas)) if ospas else None,
            "ospa_p95_m": float(np.percentile(ospas, 95)) if ospas else None,
            "peer_assigned_error_mean_m": float(np.mean(errs)) if errs else None,
            "identity_swaps": int(swaps)}


def sonar_stats(world_log, n_vehicles: int, t_end: float) -> dict:
    """Contacts per vehicle-minute by truth label (peer, obstacle, false alarm) from the world log."""
    rows = world_log.by_kind.get("sonar", []) if world_log is not None else []
    labels = np.fromiter((lab for r in rows for lab in r.get("labels", ())), int)
    minutes = max(n_vehicles, 1) * max(t_end, 1e-9) / 60.0
    if not rows:
        return {"sonar_peer_detections_per_vehicle_min": 0.0, "sonar_obstacle_returns_per_vehicle_min": 0.0,
                "sonar_false_alarms_per_vehicle_min": 0.0}
    return {"sonar_peer_detections_per_vehicle_min": float((labels >= 0).sum() / minutes),
            "sonar_obstacle_returns_per_vehicle_min": float((labels == -1).sum() / minutes),
            "sonar_false_alarms_per_vehicle_min": float((labels == -2).sum() / minutes)}

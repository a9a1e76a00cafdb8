"""Non-stationary measurement noise: a bank of six-state Gaussian Markov models (sec. 5.3, eqs. 63-75).

One Markov chain per measurement channel (12 channels, state order ``u v w p q r x y z phi theta psi``)
over the states ``nominal, +reliable, -reliable, +unreliable, -unreliable, fault``. Every non-fault
state owns a univariate rate-limited white-noise generator ``(mu, sigma, rate)``; all generators run
at every sample, the chain picks which one the channel outputs. The fault state outputs NaN.

Decisions on the chapter's text (see docs/estimation.md):
- eq. 64 prints only the bounded increment; the output is ``y(k) = y(k-1) + sign(d) min(|d|, b)``
  with ``d = y^-(k) - y(k-1)``.
- the rate limit ``n_i`` is a per-second rate: the step bound is ``b = n_i T`` (``rate_limit =
  "per_second"``), so the noise does not change character with the sample time. ``"per_step"``
  (``b = n_i``) is available for comparison. The printed ``n_i / T`` has the wrong units.
- the transition matrices are per sample: the chain switches once per sample time ``T``.
- rows of the transition matrices are renormalized to sum to 1 (they are printed to 1e-4).
- mixing (eq. 75) is applied as printed, ``noise <- S_y @ noise``, with faulted channels entering
  the product as 0 and staying NaN on output.
"""
from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from config.fields import param
from vehicle import kernels
from vehicle.kernels import noise as knoise
from vehicle.state import N_STATES, STATE_NAMES

MODE_NAMES = ("nominal", "+reliable", "-reliable", "+unreliable", "-unreliable", "fault")
NOMINAL, FAULT = 0, 5
N_MODES = 6
N_GEN = 5            # non-fault states, each with its own generator
_DATA_FILE = Path(__file__).resolve().parents[2] / "config" / "data" / "measurement_noise.toml"


def _data_text() -> str:
    """The packaged ``config/data/measurement_noise.toml`` (importlib.resources, file fallback)."""
    try:
        from importlib.resources import files
        return files("config").joinpath("data/measurement_noise.toml").read_text()
    except (ModuleNotFoundError, FileNotFoundError, OSError):   # pragma: no cover - source checkout
        return _DATA_FILE.read_text()


def _strip_fault(row: Sequence[float], what: str) -> tuple[float, ...]:
    vals = tuple(float(v) for v in row)
    if len(vals) == N_MODES:                       # chapter form: fault entry is (NaN, NaN, NaN)
        if not np.isnan(vals[-1]):
            raise ValueError(f"{what}: the 6th (fault) entry must be nan, got {vals[-1]}")
        vals = vals[:N_GEN]
    if len(vals) != N_GEN or not all(np.isfinite(vals)):
        raise ValueError(f"{what}: need {N_GEN} finite values (nominal, +rel, -rel, +unrel, -unrel)")
    return vals


def _doc_to_fields(doc: dict) -> dict:
    """Expand the per-sensor tables of the data file into per-channel fields."""
    per_channel: dict[str, dict] = {}
    for sensor, tab in doc["sensors"].items():
        for ch in tab["channels"]:
            if ch not in STATE_NAMES or ch in per_channel:
                raise ValueError(f"sensors.{sensor}: bad or duplicate channel {ch!r}")
            per_channel[ch] = tab
    if set(per_channel) != set(STATE_NAMES):
        raise ValueError(f"sensors: channels missing: {sorted(set(STATE_NAMES) - set(per_channel))}")
    rows = [per_channel[ch] for ch in STATE_NAMES]
    return dict(
        mu=tuple(_strip_fault(r["mu"], "mu") for r in rows),
        sigma=tuple(_strip_fault(r["sigma"], "sigma") for r in rows),
        rate=tuple(_strip_fault(r["rate"], "rate") for r in rows),
        transition=tuple(tuple(tuple(float(v) for v in row) for row in r["transition"]) for r in rows),
        S_y=tuple(tuple(float(v) for v in row) for row in doc["mixing"]["S_y"]),
        rate_limit=str(doc.get("rate_limit", "per_second")),
    )


@functools.lru_cache(maxsize=1)
def _packaged_fields() -> dict:
    return _doc_to_fields(tomllib.loads(_data_text()))


def _default(name: str):
    return lambda: _packaged_fields()[name]


@dataclass(frozen=True, kw_only=True)
class MeasurementNoiseParams:
    """The 12 channel models of eqs. 65-74 and the mixing of eq. 75 (defaults: the packaged data file).

    Per channel, ``mu``, ``sigma``, ``rate`` hold the five non-fault states (nominal, +reliable,
    -reliable, +unreliable, -unreliable); the fault state is NaN by definition. A sixth ``nan`` entry
    (the chapter's form) is accepted and dropped.
    """
    mu: tuple[tuple[float, ...], ...] = param(None, "channel unit", "eqs. 65, 67, 69, 71, 73",
                                              "mean of each state's generator, 12 x 5",
                                              default_factory=_default("mu"))
    sigma: tuple[tuple[float, ...], ...] = param(None, "channel unit", "eqs. 65, 67, 69, 71, 73",
                                                 "standard deviation of each state's generator, 12 x 5",
                                                 default_factory=_default("sigma"))
    rate: tuple[tuple[float, ...], ...] = param(None, "channel unit / s", "eqs. 64-73",
                                                "rate limit n_i of each state's generator, 12 x 5",
                                                default_factory=_default("rate"))
    transition: tuple[tuple[tuple[float, ...], ...], ...] = param(
        None, "1 per sample", "eqs. 66, 68, 70, 72, 74",
        "6x6 per-sample switching probabilities of each channel (rows renormalized), 12 x 6 x 6",
        default_factory=_default("transition"))
    S_y: tuple[tuple[float, ...], ...] = param(None, "-", "eq. 75 (as printed)",
                                               "12x12 mixing of the noise channels, noise <- S_y @ noise",
                                               default_factory=_default("S_y"))
    rate_limit: str = param("per_second", "-", "eq. 64 (decision)",
                            "'per_second': step bound rate*T; 'per_step': step bound rate",
                            choices=("per_second", "per_step"))
    initial_mode: int = param(NOMINAL, "-", "design choice", "Markov state of every channel at t = 0")

    def __post_init__(self) -> None:
        put = functools.partial(object.__setattr__, self)
        for name in ("mu", "sigma", "rate"):
            rows = getattr(self, name)
            if len(rows) != N_STATES:
                raise ValueError(f"{name}: need {N_STATES} channels, got {len(rows)}")
            put(name, tuple(_strip_fault(r, f"{name}[{i}]") for i, r in enumerate(rows)))
        if min(min(r) for r in self.sigma) < 0 or min(min(r) for r in self.rate) < 0:
            raise ValueError("sigma and rate must be >= 0")
        T = np.asarray(self.transition, dtype=float)
        if T.shape != (N_STATES, N_MODES, N_MODES) or not np.all(np.isfinite(T)) or np.any(T < 0):
            raise ValueError(f"transition: need {N_STATES} non-negative 6x6 matrices, got shape {T.shape}")
        sums = T.sum(axis=2)
        if np.max(np.abs(sums - 1.0)) > 1e-3:
            raise ValueError(f"transition: rows must sum to 1 (within 1e-3), worst {sums.flat[np.argmax(np.abs(sums - 1))]}")
        off = np.abs(sums - 1.0) > 1e-12                            # renormalize (printed to 1e-4);
        T[off] = T[off] / sums[off][:, None]                        # idempotent for normalized rows
        put("transition", tuple(tuple(tuple(float(v) for v in row) for row in m) for m in T))
        S = np.asarray(self.S_y, dtype=float)
        if S.shape != (N_STATES, N_STATES) or not np.all(np.isfinite(S)):
            raise ValueError(f"S_y: need a finite {N_STATES}x{N_STATES} matrix, got shape {S.shape}")
        put("S_y", tuple(tuple(float(v) for v in row) for row in S))
        if self.rate_limit not in ("per_second", "per_step"):
            raise ValueError("rate_limit must be 'per_second' or 'per_step'")
        if not 0 <= int(self.initial_mode) < N_MODES:
            raise ValueError("initial_mode must be a state index 0..5")

    @classmethod
    def default(cls) -> "MeasurementNoiseParams":
        """The packaged chapter parameters (``config/data/measurement_noise.toml``)."""
        return cls()

    @classmethod
    def from_toml(cls, path: str | Path, **overrides) -> "MeasurementNoiseParams":
        """Parameters from a data file in the format of the packaged one."""
        fields = _doc_to_fields(tomllib.loads(Path(path).read_text()))
        return cls(**{**fields, **overrides})

    def step_bound(self, T: float) -> np.ndarray:
        """Largest change of each generator's output per sample, (12, 5) (eq. 64)."""
        rate = np.asarray(self.rate, dtype=float)
        return rate * T if self.rate_limit == "per_second" else rate

    def stationary_mode_probabilities(self) -> np.ndarray:
        """Stationary distribution of each channel's Markov chain, (12, 6)."""
        T = np.asarray(self.transition)
        out = np.empty((N_STATES, N_MODES))
        for c in range(N_STATES):                     # 12 tiny eigenproblems, not a hot path
            w, v = np.linalg.eig(T[c].T)
            p = np.real(v[:, np.argmin(np.abs(w - 1.0))])
            out[c] = p / p.sum()
        return out


def rate_limit(previous: np.ndarray, proposal: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Eq. 64: move from ``previous`` towards ``proposal`` by at most ``bound`` (elementwise)."""
    d = proposal - previous
    return previous + np.sign(d) * np.minimum(np.abs(d), bound)      # eq. 64


def mix(S_y: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Eq. 75, ``noise <- S_y @ noise`` over the last axis; NaN (faulted) channels enter as 0 and stay NaN."""
    bad = np.isnan(noise)
    out = np.einsum("ij,...j->...i", S_y, np.where(bad, 0.0, noise))   # eq. 75
    out[bad] = np.nan
    return out


def _switch(modes: np.ndarray, cumT: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One Markov step per channel: ``modes`` (..., 12), ``cumT`` (12, 6, 6) row-cumsums, ``u`` uniforms."""
    cum = cumT[np.arange(N_STATES), modes]                           # (..., 12, 6)
    return np.minimum((u[..., None] > cum).sum(axis=-1), N_MODES - 1)


def _resolve_channels(channels: Iterable[int | str]) -> np.ndarray:
    idx = []
    for c in np.atleast_1d(np.asarray(list(channels), dtype=object)):
        if isinstance(c, str):
            if c not in STATE_NAMES:
                raise ValueError(f"unknown channel {c!r}; choose from {STATE_NAMES}")
            idx.append(STATE_NAMES.index(c))
        else:
            i = int(c)
            if not 0 <= i < N_STATES:
                raise ValueError(f"channel index {i} out of range")
            idx.append(i)
    return np.asarray(idx, dtype=int)


class GaussMarkovBank:
    """Additive measurement noise of one vehicle's 12 channels.

    ``sample(t=None)`` draws the noise of the next sample (time ``t``; by default ``k T``, the bank's
    own clock): the chains switch (from the second sample on), every generator takes one
    rate-limited step, each channel outputs its current state's generator (NaN in the fault state or
    inside a forced fault window), and the channels are mixed by ``S_y``. ``modes`` is the state index
    per channel of the last sample (5 = fault, forced faults included). The number of random draws per
    sample is fixed, so forcing faults does not change the rest of the stream.
    """

    def __init__(self, params: MeasurementNoiseParams, rng: np.random.Generator, T: float) -> None:
        if not T > 0:
            raise ValueError("sample time T must be > 0")
        self.params = params
        self.T = float(T)
        self._rng = rng
        self._mu = np.asarray(params.mu, dtype=float)              # (12, 5)
        self._sigma = np.asarray(params.sigma, dtype=float)
        self._bound = np.ascontiguousarray(params.step_bound(self.T), dtype=float)
        self._cumT = np.cumsum(np.asarray(params.transition), axis=2)
        self._cumT[..., -1] = 1.0
        self._S_y = np.asarray(params.S_y, dtype=float)
        self._gen = self._mu.copy()                                  # generator outputs y(k-1), start at mu
        self._chain = np.full(N_STATES, int(params.initial_mode), dtype=np.int64)
        self._forced: list[tuple[np.ndarray, float, float]] = []
        self._k = 0
        self.t = 0.0                                                 # time of the last sample
        self.modes = self._chain.copy()

    def force_fault(self, channels: Iterable[int | str], *times: float, until_t: float | None = None,
                    t_start: float | None = None, t_end: float | None = None) -> None:
        """Force ``channels`` (indices or names) into the fault state (NaN output).

        ``force_fault(ch, until_t)``: from now until ``until_t`` (exclusive);
        ``force_fault(ch, t_start, t_end)`` (or the keywords): for samples with ``t_start <= t < t_end``.
        The Markov chains keep running underneath, so the channel resumes in whatever state its
        chain is in.
        """
        idx = _resolve_channels(channels)
        if len(times) == 1 and until_t is None and t_start is None and t_end is None:
            until_t = times[0]
        elif len(times) == 2 and until_t is None and t_start is None and t_end is None:
            t_start, t_end = times
        elif times or (until_t is not None and (t_start is not None or t_end is not None)):
            raise TypeError("force_fault(channels, until_t) or force_fault(channels, t_start, t_end)")
        if until_t is not None:
            t_start, t_end = None, until_t
        if t_end is None:
            raise TypeError("force_fault needs until_t or t_end")
        start = -np.inf if t_start is None else float(t_start)
        if not float(t_end) > start:
            raise ValueError("fault window must end after it starts")
        mask = np.zeros(N_STATES, dtype=bool)
        mask[idx] = True
        self._forced.append((mask, start, float(t_end)))

    def clear_faults(self) -> None:
        self._forced.clear()

    def forced_mask(self, t: float) -> np.ndarray:
        """Channels inside a forced fault window at time ``t``."""
        mask = np.zeros(N_STATES, dtype=bool)
        for m, a, b in self._forced:
            if a <= t < b:
                mask |= m
        return mask

    def sample(self, t: float | None = None) -> np.ndarray:
        """The mixed additive noise of the next sample, (12,), NaN on faulted channels."""
        t = self._k * self.T if t is None else float(t)
        u = self._rng.random(N_STATES)
        z = self._rng.standard_normal((N_STATES, N_GEN))
        if kernels.compiled():                                      # same draws, compiled arithmetic
            noise, self.modes = knoise.bank_step(self._gen, self._chain, self._cumT, self._mu, self._sigma,
                                                 self._bound, self._S_y, u, z, self.forced_mask(t),
                                                 self._k > 0)
            self.t = t
            self._k += 1
            return noise
        if self._k > 0:                                             # once per sample time T
            self._chain = _switch(self._chain, self._cumT, u)
        proposal = self._mu + self._sigma * z                        # eq. 63
        self._gen = rate_limit(self._gen, proposal, self._bound)     # eq. 64
        modes = self._chain.copy()
        modes[self.forced_mask(t)] = FAULT
        raw = self._gen[np.arange(N_STATES), np.minimum(modes, N_GEN - 1)]
        raw = np.where(modes == FAULT, np.nan, raw)                  # sec. 5.3.1
        self.modes, self.t = modes, t
        self._k += 1
        return mix(self._S_y, raw)                                   # eq. 75


def simulate_noise(params: MeasurementNoiseParams, rng: np.random.Generator, T: float,
                   n_steps: int, n_copies: int = 1) -> np.ndarray:
    """``n_copies`` independent banks for ``n_steps`` samples, vectorized: (n_steps, n_copies, 12).

    Same model as :class:`GaussMarkovBank` (no forced faults); for statistics and tests.
    """
    mu = np.asarray(params.mu, dtype=float)
    sigma = np.asarray(params.sigma, dtype=float)
    bound = params.step_bound(T)
    cumT = np.cumsum(np.asarray(params.transition), axis=2)
    cumT[..., -1] = 1.0
    S_y = np.asarray(params.S_y, dtype=float)
    gen = np.broadcast_to(mu, (n_copies, N_STATES, N_GEN)).copy()
    chain = np.full((n_copies, N_STATES), int(params.initial_mode), dtype=int)
    out = np.empty((n_steps, n_copies, N_STATES))
    for k in range(n_steps):                                          # time loop (not over rows)
        u = rng.random((n_copies, N_STATES))
        z = rng.standard_normal((n_copies, N_STATES, N_GEN))
        if k > 0:
            chain = _switch(chain, cumT, u)
        gen = rate_limit(gen, mu + sigma * z, bound)
        raw = np.take_along_axis(gen, np.minimum(chain, N_GEN - 1)[..., None], axis=-1)[..., 0]
        out[k] = mix(S_y, np.where(chain == FAULT, np.nan, raw))
    return out


def stationary_noise_stats(params: MeasurementNoiseParams, T: float, *, seed: int = 0,
                           n_steps: int = 4000, n_copies: int = 64, burn_in: int = 1000,
                           block: int = 50) -> dict[str, np.ndarray]:
    """Monte-Carlo statistics of the bank's stationary output per channel (NaN samples excluded).

    Returns ``mean``, ``var`` (sample variance), ``long_run_var`` (variance of block means times the
    block length: the white-noise variance with the same low-frequency power, which is what a filter
    averaging many samples feels), and ``fault_share``. Deterministic for a given ``seed``.
    """
    from config.seeding import rng as make_rng
    y = simulate_noise(params, make_rng(seed, "stationary_noise_stats"), T, n_steps, n_copies)[burn_in:]
    finite = np.isfinite(y)
    fault_share = 1.0 - finite.mean(axis=(0, 1))
    yz = np.where(finite, y, np.nan)
    mean = np.nanmean(yz, axis=(0, 1))
    var = np.nanvar(yz, axis=(0, 1))
    nb = yz.shape[0] // block
    blocks = np.nanmean(yz[: nb * block].reshape(nb, block, n_copies, N_STATES), axis=1)
    long_run = np.nanvar(blocks, axis=(0, 1)) * block
    return {"mean": mean, "var": var, "long_run_var": long_run, "fault_share": fault_share}


__all__ = ["MODE_NAMES", "NOMINAL", "FAULT", "MeasurementNoiseParams", "GaussMarkovBank", "rate_limit",
           "mix", "simulate_noise", "stationary_noise_stats"]

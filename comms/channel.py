"""Acoustic channel model between two vehicles, in simulation time (pure: no zenoh, no clocks).

Every estimate broadcast goes through one :class:`Link` per (sender, receiver) pair:

- range: a message whose transmitter-receiver distance (true positions, 2-D) exceeds ``range_m``
  is dropped ("range");
- loss: with ``burst_length`` <= 1 each message is lost independently with ``loss_prob``
  ("loss"); with ``burst_length`` > 1 a two-state Gilbert-Elliott chain (good: delivered, bad:
  lost, "burst") steps once per message, with

      r = P(bad -> good)  = 1 / burst_length                  (mean bad sojourn = burst_length)
      p = P(good -> bad)  = loss_prob * r / (1 - loss_prob)   (stationary P(bad) = p/(p+r) = loss_prob)

  which needs ``loss_prob <= burst_length / (1 + burst_length)`` (p <= 1). The chain starts in its
  stationary distribution and keeps stepping on messages dropped for range;
- delay: a delivered message arrives at ``t_send + delay_s + U(0, jitter_s)``; a dropped one has
  ``t_arrive = inf``.

Every :meth:`Link.transmit` call draws exactly :data:`DRAWS_PER_CALL` uniforms whatever the
outcome, so a link's outcomes are a pure function of (seed, sender, receiver, number of calls).
"""
from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

from comms.acoustic.modems import PRESETS
from comms.acoustic.payload import LAYOUTS
from config.fields import param
from config.seeding import rng

MACS = ("broadcast", "tdma", "poll", "event")
SLOT_REUSE = ("off", "handover")   # poll / event: a released TDMA slot goes to one beneficiary (mac.py)
BROADCAST_PHASES = ("aligned", "random")
DRAWS_PER_CALL = 3  # [chain step / Bernoulli loss, unused-or-loss, jitter]
_EPS_T = 1e-9       # tolerance on schedule comparisons (sums of float time steps)
MAX_WIND_MPS = 100.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class ChannelParams:
    """Acoustic link between two vehicles."""

    loss_prob: float = param(0.0, "", "design", "stationary probability that a message is lost")
    burst_length: float = param(0.0, "messages", "design",
                                "mean loss-burst length; 0 or 1 = independent (Bernoulli) losses, "
                                "> 1 = Gilbert-Elliott")
    delay_s: float = param(0.5, "s", "design (~750 m at 1500 m/s sound speed)", "fixed propagation delay")
    jitter_s: float = param(0.2, "s", "design", "uniform extra delay in [0, jitter_s]")
    range_m: float = param(1500.0, "m", "design", "messages beyond this distance are dropped")
    min_interval_s: float = param(4.0, "s", "design", "per-sender minimum interval between estimate broadcasts")
    broadcast_phase: str = param("aligned", "-", "issue 12 (design)",
                                 'broadcast MAC: "aligned" (every first broadcast at t = 0, the original '
                                 'behaviour: senders in step) or "random" (each sender starts at its own '
                                 'offset, uniform in [0, min_interval_s) from the seeded stream '
                                 '("channel", "broadcast_phase", id): clocks not in step)',
                                 choices=BROADCAST_PHASES)
    # -- the physical medium (issue 12; comms/acoustic). Unused with modem = "ideal". ------------
    modem: str = param("ideal", "-", "issue 12; comms/acoustic/modems.py",
                       'modem preset: "ideal" (delay_s + jitter_s, no airtime: the original link), '
                       '"fsk80", "psk1000", "psk5000"',
                       choices=tuple(PRESETS))
    report_layout: str = param("compact", "-", "issue 12; comms/acoustic/payload.py",
                               'acoustic own-state report: "compact" (bit-packed, 15 bytes, 18 with '
                               'intent) or "wide" (byte-aligned, 25 / 31 bytes)',
                               choices=LAYOUTS)
    mac: str = param("broadcast", "-", "issue 12",
                     'medium access: "broadcast" (periodic, min_interval_s), "tdma", "poll", "event"',
                     choices=MACS)
    sound_speed_mps: float = param(1500.0, "m/s", "ns-3 UanPropModelThorp, UnetStack, muNet",
                                   "speed of sound: propagation delay = range / c")
    interference_range_m: float = param(3000.0, "m", "design (UnetStack: 2000 m comm / 3000 m interference)",
                                        "frames from senders within this range of a receiver collide there")
    spreading_k: float = param(1.5, "-", "ns-3 UanPropModelThorp SpreadCoef", "geometric spreading exponent k")
    wind_mps: float = param(1.0, "m/s", "ns-3 UanNoiseModelDefault Wind", "wind speed of the ambient-noise model")
    shipping: float = param(0.0, "-", "ns-3 UanNoiseModelDefault Shipping", "shipping activity 0..1 of the noise model")
    per_model: str = param("ber", "-", "ns-3 UanPhyPerCommonModes / UanPhyPerGenDefault",
                           '"ber": PER = 1 - (1 - BER)^bits; "threshold": lost below snr_threshold_db',
                           choices=("ber", "threshold"))
    snr_threshold_db: float = param(8.0, "dB", "ns-3 UanPhyPerGenDefault Threshold",
                                    'SNR below which a frame is lost (per_model = "threshold")')
    # -- medium access (comms/acoustic/mac.py, issue 12 part B) ----------------------------------
    tdma_guard_s: float = param(0.3, "s", "DESERT sea-trial script, EvoLogics, 12 s frame of 4 slots "
                                "(ACOUSTIC-NOTES)", "guard time at the end of each TDMA slot (>= T)")
    tdma_max_range_m: float = param(300.0, "m", "ACOUSTIC-NOTES worked example (4 vehicles ~300 m apart)",
                                    "largest sender-receiver distance a TDMA slot budgets propagation for")
    poll_sigma_m: float = param(3.0, "m", "design choice (0.1 f, f = 30 m)",
                                "poll: request a report when a peer belief's position sigma "
                                "(sqrt trace of its 2x2 covariance) exceeds this")
    event_threshold_m: float = param(2.0, "m", "design choice",
                                     "event: report when the peers' prediction of this vehicle is "
                                     "further than this from its own estimate")
    event_max_silence_s: float = param(30.0, "s", "design choice (half of peers.silence_s)",
                                       "event: report at least this often")
    slot_reuse: str = param("handover", "-", "issue 24 (docs/schemes.md, slot handover)",
                            'poll / event: "handover" (a vehicle that reported since its last own slot '
                            'hands its next slot to the vehicle half a cycle on) or "off" (own slots only)')

    def __post_init__(self) -> None:
        for name in ("loss_prob", "burst_length", "delay_s", "jitter_s", "range_m", "min_interval_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        if not 0.0 <= self.loss_prob <= 1.0:
            raise ValueError(f"loss_prob must be in [0, 1], got {self.loss_prob!r}")
        if self.burst_length < 0.0 or 0.0 < self.burst_length < 1.0:
            raise ValueError(f"burst_length must be 0 or >= 1 (messages), got {self.burst_length!r}")
        if self.gilbert_elliott and self.loss_prob > self.burst_length / (1.0 + self.burst_length):
            raise ValueError(
                f"loss_prob {self.loss_prob} is not reachable with mean burst {self.burst_length}: "
                f"Gilbert-Elliott needs loss_prob <= burst_length/(1+burst_length) = "
                f"{self.burst_length / (1.0 + self.burst_length):.4g}")
        for name in ("delay_s", "jitter_s", "min_interval_s"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.range_m <= 0.0:
            raise ValueError(f"range_m must be > 0, got {self.range_m!r}")
        from comms.acoustic.modems import PRESETS
        from comms.acoustic.payload import C_POS_WRAP, LAYOUTS
        if self.modem not in PRESETS:
            raise ValueError(f"modem must be one of {sorted(PRESETS)}, got {self.modem!r}")
        if self.broadcast_phase not in BROADCAST_PHASES:
            raise ValueError(f"broadcast_phase must be one of {list(BROADCAST_PHASES)}, got {self.broadcast_phase!r}")
        if self.report_layout not in LAYOUTS:
            raise ValueError(f"report_layout must be one of {list(LAYOUTS)}, got {self.report_layout!r}")
        if self.report_layout == "compact" and self.modem != "ideal" and self.range_m > 0.45 * C_POS_WRAP:
            raise ValueError(f"range_m {self.range_m} m is too long for the compact report, whose "
                             f"positions are exact within {0.5 * C_POS_WRAP:.1f} m of the receiver "
                             f"(at most {0.45 * C_POS_WRAP:.0f} m; or report_layout = \"wide\")")
        if self.mac not in MACS:
            raise ValueError(f"mac must be one of {list(MACS)}, got {self.mac!r}")
        if self.slot_reuse not in SLOT_REUSE:
            raise ValueError(f"slot_reuse must be one of {list(SLOT_REUSE)}, got {self.slot_reuse!r}")
        if self.per_model not in ("ber", "threshold"):
            raise ValueError(f'per_model must be "ber" or "threshold", got {self.per_model!r}')
        for name in ("sound_speed_mps", "interference_range_m", "spreading_k", "wind_mps", "shipping",
                     "snr_threshold_db"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        if self.sound_speed_mps <= 0:
            raise ValueError(f"sound_speed_mps must be > 0, got {self.sound_speed_mps!r}")
        if self.interference_range_m < self.range_m:
            raise ValueError(f"interference_range_m ({self.interference_range_m}) must be >= range_m "
                             f"({self.range_m}): a sender heard is a sender that interferes")
        if self.spreading_k < 0 or self.wind_mps < 0 or not 0.0 <= self.shipping <= 1.0:
            raise ValueError("spreading_k and wind_mps must be >= 0 and shipping in [0, 1]")
        if self.wind_mps > MAX_WIND_MPS:    # the Wenz wind term 10^(7.5 sqrt(w)/10) overflows far beyond
            raise ValueError(f"wind_mps must be <= {MAX_WIND_MPS:g} m/s (a hurricane is ~70), got {self.wind_mps!r}")
        for name in ("tdma_guard_s", "tdma_max_range_m", "poll_sigma_m", "event_threshold_m",
                     "event_max_silence_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
            if v < 0 or (v == 0 and name != "tdma_guard_s"):
                raise ValueError(f"{name} must be > 0, got {v!r}")

    @property
    def physical(self) -> bool:
        """True when a physical acoustic modem (not "ideal") carries the peer traffic."""
        return self.modem != "ideal"

    @property
    def gilbert_elliott(self) -> bool:
        """True when losses come in bursts (``burst_length > 1``)."""
        return self.burst_length > 1.0

    def transition_probs(self) -> tuple[float, float]:
        """Gilbert-Elliott ``(p, r)``: P(good -> bad), P(bad -> good) per message."""
        if not self.gilbert_elliott:
            return self.loss_prob, 1.0 - self.loss_prob  # memoryless chain: same marginals
        r = 1.0 / self.burst_length
        if self.loss_prob >= 1.0:
            return 1.0, 0.0
        return self.loss_prob * r / (1.0 - self.loss_prob), r


class Delivery(NamedTuple):
    """Outcome of one transmission. ``t_arrive`` is ``inf`` when not delivered."""

    delivered: bool
    t_arrive: float
    reason: str  # "ok" | "loss" | "burst" | "range"


class Link:
    """The one-way acoustic link ``sender -> receiver``, with its own random stream
    ``config.seeding.rng(seed, "channel", sender, receiver)``."""

    def __init__(self, params: ChannelParams, seed: int, sender: int, receiver: int) -> None:
        self.params = params
        self.sender = sender
        self.receiver = receiver
        self._rng = rng(seed, "channel", sender, receiver)
        self._p, self._r = params.transition_probs()
        # Initial chain state from the stationary distribution (one draw, at construction).
        self._bad = bool(self._rng.random() < params.loss_prob) if params.gilbert_elliott else False
        self.calls = 0

    def transmit(self, seq: int, t_send: float, tx_pos, rx_pos) -> Delivery:
        """Send message ``seq`` at sim time ``t_send`` from true position ``tx_pos`` to ``rx_pos``
        (x, y[, z]; only x, y are used). ``seq`` is bookkeeping only: it does not change the draws."""
        u_chain, u_loss, u_jit = self._rng.random(DRAWS_PER_CALL)
        self.calls += 1
        P = self.params
        if P.gilbert_elliott:
            # one chain step per message: good -> bad with p, bad -> good with r
            self._bad = (u_chain >= self._r) if self._bad else (u_chain < self._p)
            lost, why = self._bad, "burst"
        else:
            lost, why = bool(u_loss < P.loss_prob), "loss"
        if math.hypot(tx_pos[0] - rx_pos[0], tx_pos[1] - rx_pos[1]) > P.range_m:
            return Delivery(False, math.inf, "range")
        if lost:
            return Delivery(False, math.inf, why)
        return Delivery(True, float(t_send) + P.delay_s + P.jitter_s * float(u_jit), "ok")


    def loss_step(self) -> str | None:
        """The loss overlay alone, for the physical medium (comms/acoustic/medium.py): draws
        :data:`DRAWS_PER_CALL` uniforms like :meth:`transmit`, steps the Gilbert-Elliott chain once,
        and returns ``"loss"`` / ``"burst"`` when this frame is lost by the overlay, else None."""
        u_chain, u_loss, _ = self._rng.random(DRAWS_PER_CALL)
        self.calls += 1
        P = self.params
        if P.gilbert_elliott:
            self._bad = (u_chain >= self._r) if self._bad else (u_chain < self._p)
            return "burst" if self._bad else None
        return "loss" if u_loss < P.loss_prob else None


class SendSchedule:
    """Sender-side rate limit: at most one broadcast per ``min_interval_s`` of sim time."""

    def __init__(self, min_interval_s: float, start_s: float = 0.0) -> None:
        if isinstance(min_interval_s, bool) or not math.isfinite(min_interval_s) or min_interval_s < 0:
            raise ValueError(f"min_interval_s must be a finite number >= 0, got {min_interval_s!r}")
        if not (math.isfinite(start_s) and start_s >= 0):
            raise ValueError(f"start_s must be a finite number >= 0, got {start_s!r}")
        self.min_interval_s = float(min_interval_s)
        self.start_s = float(start_s)
        self.last: float | None = None

    def due(self, t: float) -> bool:
        """True when a broadcast at sim time ``t`` is allowed (the first one from ``start_s`` on)."""
        if self.last is None:
            return t >= self.start_s - _EPS_T * max(1.0, abs(t))
        return t - self.last >= self.min_interval_s - _EPS_T * max(1.0, abs(t))

    def mark(self, t: float) -> None:
        """Record a broadcast at sim time ``t``."""
        self.last = float(t)

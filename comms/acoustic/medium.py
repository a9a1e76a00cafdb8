"""The physical acoustic medium, in simulation time, from true positions (pure: no zenoh, no clocks).

Each vehicle's modem sees the medium from the receiver's side (ARCHITECTURE.md, "Channel model
placement"): every frame any peer put on the water reaches it as a message carrying the payload
bytes and medium metadata (sender's TRUE position and send time); :class:`ModemRx` turns them
into receptions.

For a frame of ``n`` bytes sent at ``t_s`` from ``p_s`` to a receiver at ``p_r`` (d = |p_s - p_r|,
3-D):

- propagation: it arrives over ``[t_s + d/c, t_s + d/c + airtime)``, ``c = sound_speed_mps``,
  ``airtime = 8 n / bit_rate`` (:meth:`ModemPreset.airtime_s`; a payload needing more than the
  preset's ``max_frames`` frames is refused at the sender);
- passive sonar equation: ``SNR = SL - TL(d) - NL`` (dB), with
  ``TL = k 10 log10(d) + (d / 1000) alpha(f_c)``, ``k = spreading_k`` (1.5), ``alpha`` Thorp's
  absorption in dB/km (ns-3 ``UanPropModelThorp``), and ``NL`` the Urick/Wenz ambient noise
  spectral density (turbulence, shipping, wind, thermal; ns-3 ``UanNoiseModelDefault``)
  integrated over the preset's band ``[f_c - B/2, f_c + B/2]``;
- packet error from SNR: ``per_model = "ber"``: ``Eb/N0 = SNR B / R``, BER of the preset's
  modulation (ns-3 ``UanPhyPerCommonModes``: BPSK ``0.5 erfc(sqrt(EbN0))``, QPSK
  ``0.5 erfc(sqrt(EbN0/2))``, BFSK ``0.5 erfc(sqrt(EbN0/2))``), ``PER = 1 - (1 - BER)^(8 n)``;
  ``per_model = "threshold"``: lost when ``SNR < snr_threshold_db`` (ns-3 ``UanPhyPerGenDefault``, 8 dB);
- half-duplex: a reception that overlaps one of the receiver's own transmissions is lost;
- collisions (protocol model, as UnetStack's): two receptions that overlap in time at a receiver
  are both lost when both senders are within ``interference_range_m`` of it;
- the Bernoulli / Gilbert-Elliott overlay of :class:`comms.channel.Link` (``loss_prob``,
  ``burst_length``), one chain step per frame;
- comms faults: a receiver in a modem outage (``rx``) loses what overlaps the outage; frames
  between two partitioned groups do not reach (and do not interfere).

A reception is DECIDED at the first sample ``t >= t_end`` (PLAN decision 1): with the lockstep
protocol and ``tick_s == T`` every frame sent before ``t_end`` (hence every frame that can overlap
it) has been heard by then. The drop reason is the first that applies, in the order of
:data:`REASONS` after "ok". Determinism: on hearing a frame the receiver draws exactly
:data:`DRAWS_PER_FRAME` uniforms from the link's stream ``rng(seed, "medium", sender, receiver)``
(PER) plus :data:`comms.channel.DRAWS_PER_CALL` from the overlay link's own stream, whatever the
outcome.
"""
from __future__ import annotations

import dataclasses
import math
from collections import Counter
from typing import NamedTuple

import numpy as np

from comms.acoustic.modems import ModemPreset, preset
from config.seeding import rng

DRAWS_PER_FRAME = 1
REASONS = ("ok", "partition", "outage", "range", "half_duplex", "collision", "snr", "loss", "burst")
NOISE_BAND_POINTS = 201       # Simpson points of the band integral
_EPS = 1e-9


# --------------------------------------------------------------------------------------------------
# the published formulas
# --------------------------------------------------------------------------------------------------

def thorp_db_per_km(f_khz: float) -> float:
    """Thorp's absorption (dB/km) at ``f_khz`` kHz (ns-3 ``UanPropModelThorp::GetAttenDbKm``)."""
    f2 = f_khz * f_khz
    if f_khz >= 0.4:
        return 0.11 * f2 / (1 + f2) + 44 * f2 / (4100 + f2) + 2.75e-4 * f2 + 0.003
    return 0.002 + 0.11 * (f2 / (1 + f2)) + 0.011 * f2


def transmission_loss_db(d_m: float, f_khz: float, k: float = 1.5) -> float:
    """``k 10 log10(d) + d/1000 alpha(f)`` (d in m; ns-3 ``GetPathLossDb``). 0 below 1 m."""
    d = max(float(d_m), 1.0)
    return k * 10.0 * math.log10(d) + d / 1000.0 * thorp_db_per_km(f_khz)


def noise_psd_db(f_khz, wind_mps: float = 1.0, shipping: float = 0.0):
    """Ambient noise spectral density, dB re 1 uPa^2/Hz (Urick; ns-3 ``UanNoiseModelDefault``):
    turbulence, shipping (0..1), wind (m/s) and thermal noise summed in power."""
    f = np.asarray(f_khz, float)
    lf = np.log10(f)
    turb = 17.0 - 30.0 * lf
    ship = 40.0 + 20.0 * (shipping - 0.5) + 26.0 * lf - 60.0 * np.log10(f + 0.03)
    wind = 50.0 + 7.5 * math.sqrt(wind_mps) + 20.0 * lf - 40.0 * np.log10(f + 0.4)
    thermal = -15.0 + 20.0 * lf
    out = 10.0 * np.log10(10 ** (turb / 10) + 10 ** (ship / 10) + 10 ** (wind / 10) + 10 ** (thermal / 10))
    return float(out) if np.ndim(out) == 0 else out


def band_noise_db(carrier_hz: float, bandwidth_hz: float, wind_mps: float = 1.0,
                  shipping: float = 0.0) -> float:
    """Noise level in the band: ``10 log10( integral of 10^(N(f)/10) df )`` over
    ``[f_c - B/2, f_c + B/2]`` (f in Hz), by Simpson's rule."""
    f = np.linspace(carrier_hz - bandwidth_hz / 2, carrier_hz + bandwidth_hz / 2, NOISE_BAND_POINTS)
    p = 10 ** (noise_psd_db(f / 1000.0, wind_mps, shipping) / 10.0)
    h = (f[-1] - f[0]) / (NOISE_BAND_POINTS - 1)
    integral = h / 3 * (p[0] + p[-1] + 4 * p[1:-1:2].sum() + 2 * p[2:-1:2].sum())
    return 10.0 * math.log10(integral)


def ber(modulation: str, ebn0: float) -> float:
    """Bit error rate at linear Eb/N0 (ns-3 ``UanPhyPerCommonModes``)."""
    if modulation == "bpsk":
        return 0.5 * math.erfc(math.sqrt(ebn0))
    if modulation in ("qpsk", "fsk"):
        return 0.5 * math.erfc(math.sqrt(0.5 * ebn0))
    raise ValueError(f"no BER model for modulation {modulation!r}")


# --------------------------------------------------------------------------------------------------
# the medium's physics for one scenario
# --------------------------------------------------------------------------------------------------

class Medium:
    """The physics of one scenario's medium: ``[channel]`` parameters and the modem preset."""

    def __init__(self, channel, modem: ModemPreset | None = None) -> None:
        self.p = channel
        self.modem = modem if modem is not None else preset(channel.modem)
        if not self.modem.physical:
            raise ValueError("the ideal modem has no physical medium (use comms.channel.Link)")
        self.c = float(channel.sound_speed_mps)
        self.f_khz = self.modem.carrier_hz / 1000.0
        self.noise_db = band_noise_db(self.modem.carrier_hz, self.modem.bandwidth_hz,
                                      channel.wind_mps, channel.shipping)

    def delay_s(self, d_m: float) -> float:
        return float(d_m) / self.c

    def airtime_s(self, nbytes: int) -> float:
        return self.modem.airtime_s(nbytes)

    def tl_db(self, d_m: float) -> float:
        return transmission_loss_db(d_m, self.f_khz, self.p.spreading_k)

    def snr_db(self, d_m: float) -> float:
        return self.modem.source_level_db - self.tl_db(d_m) - self.noise_db

    def per(self, snr_db: float, nbytes: int) -> float:
        """Packet error probability of ``nbytes`` at ``snr_db``."""
        if self.p.per_model == "threshold":
            return 0.0 if snr_db >= self.p.snr_threshold_db else 1.0
        snr = 10.0 ** (snr_db / 10.0)
        b = ber(self.modem.modulation, snr * self.modem.bandwidth_hz / self.modem.bit_rate_bps)
        return -math.expm1(8 * int(nbytes) * math.log1p(-b)) if b < 1.0 else 1.0


# --------------------------------------------------------------------------------------------------
# comms faults
# --------------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class CommsFaults:
    """Modem outages ``(vehicle, tx, rx, t0, t1)`` and partitions ``(group_a, group_b, t0, t1)``;
    windows are half-open ``[t0, t1)`` in simulation time."""

    outages: tuple = ()
    partitions: tuple = ()

    @classmethod
    def from_specs(cls, specs) -> CommsFaults:
        out, parts = [], []
        for f in specs:
            kind = getattr(f, "kind", "sensor")
            t0, t1 = float(f.start_s), float(f.start_s) + float(f.duration_s)
            if kind == "modem_outage":
                d = f.direction
                out.append((int(f.vehicle), d in ("tx", "both"), d in ("rx", "both"), t0, t1))
            elif kind == "partition":
                a, b = (frozenset(int(v) for v in g) for g in f.groups)
                parts.append((a, b, t0, t1))
        return cls(tuple(out), tuple(parts))

    def tx_out(self, vid: int, t: float) -> bool:
        """True when ``vid``'s transmitter is out at ``t``."""
        return any(v == vid and tx and t0 - _EPS <= t < t1 - _EPS for v, tx, _, t0, t1 in self.outages)

    def rx_out(self, vid: int, a: float, b: float) -> bool:
        """True when ``vid``'s receiver is out during some of ``[a, b)``."""
        return any(v == vid and rx and a < t1 - _EPS and t0 < b - _EPS for v, _, rx, t0, t1 in self.outages)

    def partitioned(self, s: int, r: int, t: float) -> bool:
        """True when a frame sent by ``s`` at ``t`` cannot reach ``r``."""
        return any(((s in a and r in b) or (s in b and r in a)) and t0 - _EPS <= t < t1 - _EPS
                   for a, b, t0, t1 in self.partitions)


# --------------------------------------------------------------------------------------------------
# one vehicle's modem, receiver side
# --------------------------------------------------------------------------------------------------

@dataclasses.dataclass
class Heard:
    """A frame on the water as one receiver sees it (arrival interval at the receiver)."""

    sender: int
    seq: int
    kind: str
    t_send: float
    payload: bytes
    d: float
    t_start: float
    t_end: float
    u_per: float
    overlay: str | None       # "loss" / "burst" from the overlay link, or None
    pre: str | None           # reason already known on hearing (partition / outage / range)
    interferes: bool          # within the interference range (and not partitioned)


class Reception(NamedTuple):
    sender: int
    seq: int
    kind: str
    t_send: float
    t_start: float
    t_end: float
    delivered: bool
    reason: str
    d: float
    snr_db: float
    payload: bytes


class ModemRx:
    """Vehicle ``vid``'s half-duplex modem: its own transmissions and the frames it hears.

    ``overlay_links`` maps sender -> :class:`comms.channel.Link` (the Bernoulli/Gilbert-Elliott
    overlay; its ``loss_step`` is called once per frame)."""

    def __init__(self, medium: Medium, seed: int, vid: int, overlay_links: dict,
                 faults: CommsFaults | None = None) -> None:
        self.m = medium
        self.vid = vid
        self.faults = faults or CommsFaults()
        self.overlay = overlay_links
        self._rng: dict[int, np.random.Generator] = {}
        self._seed = seed
        self.air: list[Heard] = []            # heard frames still relevant for interference
        self.pending: list[Heard] = []        # undecided receptions
        self.tx: list[tuple[float, float]] = []   # own transmissions [start, end)
        self.busy_until = -math.inf
        self.counts: Counter = Counter()      # (sender, reason) -> frames

    # -- sender side ---------------------------------------------------------------------------
    def busy(self, t: float) -> bool:
        """True while the modem is still transmitting at ``t``."""
        return t < self.busy_until - _EPS

    def transmit(self, t: float, nbytes: int) -> float:
        """Record an own transmission of ``nbytes`` starting at ``t``; returns its airtime.
        Raises ValueError if the modem is busy or the payload is refused (too many frames)."""
        if self.busy(t):
            raise ValueError(f"vehicle {self.vid}: modem busy until {self.busy_until:.3f} s at t = {t:.3f} s")
        air = self.m.airtime_s(nbytes)
        self.tx.append((float(t), float(t) + air))
        self.busy_until = float(t) + air
        return air

    # -- receiver side -------------------------------------------------------------------------
    def _stream(self, sender: int):
        g = self._rng.get(sender)
        if g is None:
            g = self._rng[sender] = rng(self._seed, "medium", sender, self.vid)
        return g

    def hear(self, *, sender: int, seq: int, kind: str, t_send: float, payload: bytes,
             tx_pos, rx_pos) -> Heard:
        """A frame ``sender`` put on the water at ``t_send`` from its true position ``tx_pos``;
        ``rx_pos`` is this receiver's true position (x, y, z). Draws the link's fixed number of
        uniforms and schedules the decision at the end of the reception."""
        u = float(self._stream(sender).random(DRAWS_PER_FRAME)[0])
        link = self.overlay.get(sender)
        overlay = link.loss_step() if link is not None else None
        p, q = np.asarray(tx_pos, float), np.asarray(rx_pos, float)
        d = float(math.sqrt(float(np.sum((p - q) ** 2))))
        t0 = float(t_send) + self.m.delay_s(d)
        t1 = t0 + self.m.airtime_s(len(payload))
        pre = None
        part = self.faults.partitioned(sender, self.vid, t_send)
        if part:
            pre = "partition"
        elif self.faults.rx_out(self.vid, t0, t1):
            pre = "outage"
        elif d > self.m.p.range_m:
            pre = "range"
        h = Heard(sender, int(seq), kind, float(t_send), bytes(payload), d, t0, t1, u, overlay, pre,
                  interferes=(not part) and d <= self.m.p.interference_range_m)
        self.air.append(h)
        self.pending.append(h)
        return h

    def _overlaps(self, a0: float, a1: float, b0: float, b1: float) -> bool:
        return a0 < b1 - _EPS and b0 < a1 - _EPS

    def _reason(self, h: Heard) -> tuple[str, float]:
        snr = self.m.snr_db(h.d)
        if h.pre is not None:
            return h.pre, snr
        if any(self._overlaps(h.t_start, h.t_end, a, b) for a, b in self.tx):
            return "half_duplex", snr
        if any(o is not h and o.interferes and self._overlaps(h.t_start, h.t_end, o.t_start, o.t_end)
               for o in self.air):
            return "collision", snr
        if h.u_per < self.m.per(snr, len(h.payload)):
            return "snr", snr
        if h.overlay is not None:
            return h.overlay, snr
        return "ok", snr

    def decide(self, t: float) -> list[Reception]:
        """Every reception that ended by ``t`` (``t_end <= t``), decided, in (t_end, sender, seq)
        order; counted by (sender, reason)."""
        ready = sorted((h for h in self.pending if h.t_end <= t + _EPS),
                       key=lambda h: (h.t_end, h.sender, h.seq))
        if not ready:
            return []
        done = {id(h) for h in ready}
        self.pending = [h for h in self.pending if id(h) not in done]
        out = []
        for h in ready:
            reason, snr = self._reason(h)
            self.counts[(h.sender, reason)] += 1
            out.append(Reception(h.sender, h.seq, h.kind, h.t_send, h.t_start, h.t_end, reason == "ok",
                                 reason, h.d, snr, h.payload))
        # forget what can no longer overlap an undecided or a future reception (future frames
        # start at or after t: they are sent at or after the current sample)
        horizon = min([t] + [h.t_start for h in self.pending])
        self.air = [h for h in self.air if h.t_end > horizon - _EPS]
        self.tx = [iv for iv in self.tx if iv[1] > horizon - _EPS]
        return out

    def forget(self, sender: int) -> None:
        """``sender`` is dead: drop its undecided receptions (its frames on the air still interfere)."""
        self.pending = [h for h in self.pending if h.sender != sender]

    def drop_counts(self) -> dict[str, dict[str, int]]:
        """``{"sender->vid": {reason: count}}``."""
        out: dict[str, dict[str, int]] = {}
        for (s, r), n in sorted(self.counts.items()):
            out.setdefault(f"{s}->{self.vid}", {})[r] = n
        return out

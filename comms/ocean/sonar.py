"""Imaging sonar physics: the parameters of a vehicle's sonar and the pure sonar equation.

Two kinds (issue 20, the chapter's further work 1a):

``msis``  a mechanically scanning imaging sonar (Tritech Micron DST figures): one narrow beam
          (3 deg horizontal x 35 deg vertical) on a head that turns one step per ping; a ping takes
          at least the two-way travel time 2R/c, so with R = 75 m and a 3.6 deg step a full turn
          takes 100 pings x 0.1 s = 10 s. A target is seen only when the beam sweeps over it, and
          its bearing is the head's angle.
``fls``   a multibeam forward-looking sonar (Tritech Gemini 720is figures): a 120 deg x 20 deg
          sector ahead of the bow imaged at once by 256 beams, pinging at ``ping_interval_s``
          (at most c / 2R).

Detection (noise-limited active sonar equation, Urick; DAVE's ray-based multibeam uses the same)::

    SNR = SL - 2 TL(R) + TS(aspect) - (NL - DI)          dB
    TL(R) = 20 log10(R) + alpha(f) R / 1000              spherical spreading + absorption
    P_d  = 1 / (1 + exp(-(SNR - DT) / sigma_d))          a smooth detection curve around DT

``alpha`` is Thorp's formula at the sonar's frequency (comms/acoustic/medium.py) extrapolated far
beyond the band it was fitted on: 178 dB/km at 700 kHz, inside the 150-250 dB/km published for sea
water there. ``NL`` is the Urick ambient + thermal noise integrated over the receiver band (at
700 kHz thermal noise dominates). ``TS`` of an AUV hull by aspect (angle between the target's
axis and the line of sight): ``TS_end + (TS_beam - TS_end) |sin(aspect)|``. False alarms: a Poisson
number of clutter returns per ping, uniform over the beam's footprint. Range and bearing noise:
Gaussian with the resolution's standard deviation. The elevation of a return is not resolved by
either kind (one vertical fan); a target outside the vertical beam is not seen.

Pure: no random state here; the world's simulator (world/sonar.py) draws from its own streams.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from config.fields import param

SONAR_KINDS = ("none", "msis", "fls")

# per-kind defaults of the fields whose default is 0 ("the kind's preset")
PRESETS: dict[str, dict[str, float]] = {
    "msis": {"range_m": 75.0, "beam_h_deg": 3.0, "beam_v_deg": 35.0, "sector_deg": 360.0,
             "step_deg": 3.6, "ping_interval_s": 0.0, "frequency_khz": 700.0, "bandwidth_khz": 20.0,
             "directivity_db": 26.0, "range_sigma_m": 0.25, "bearing_sigma_deg": 0.9,
             "clutter_per_ping": 0.02},
    "fls": {"range_m": 60.0, "beam_h_deg": 0.5, "beam_v_deg": 20.0, "sector_deg": 120.0,
            "step_deg": 0.0, "ping_interval_s": 0.2, "frequency_khz": 720.0, "bandwidth_khz": 20.0,
            "directivity_db": 36.0, "range_sigma_m": 0.2, "bearing_sigma_deg": 0.3,
            "clutter_per_ping": 0.3},
}
PRESET_SOURCE = {"msis": "Tritech Micron DST (3 x 35 deg, 75 m, 0.225-3.6 deg steps)",
                 "fls": "Tritech Gemini 720is (120 x 20 deg, 256 beams, <= 30 Hz)"}


@dataclass(frozen=True, kw_only=True)
class SonarParams:
    """``[sonar]``: the imaging sonar every vehicle carries (fleet-wide). Fields left at 0 take
    the kind's preset (:data:`PRESETS`), so ``kind = "msis"`` alone is a Micron DST."""

    kind: str = param("none", "-", "issue 20", '"none" (no sonar: peers only by modem), "msis" or "fls"')
    obstacles: str = param("map", "-", "issue 20",
                           '"map": obstacles from the a-priori map (sensing as without sonar); '
                           'returns near a mapped obstacle are not taken for peers')
    range_m: float = param(0.0, "m", "presets", "maximum range R (0 = the kind's preset)")
    beam_h_deg: float = param(0.0, "deg", "presets", "horizontal width of one beam")
    beam_v_deg: float = param(0.0, "deg", "presets", "vertical width of the fan (elevation not resolved)")
    sector_deg: float = param(0.0, "deg", "presets",
                              "msis: scanned sector centred on the bow (360 = all round); fls: imaged sector")
    step_deg: float = param(0.0, "deg", "presets", "msis: head step per ping")
    ping_interval_s: float = param(0.0, "s", "2R/c; presets",
                                   "time between pings; 0 = the two-way travel time 2R/c (the fastest)")
    frequency_khz: float = param(0.0, "kHz", "presets", "centre frequency (absorption, noise)")
    bandwidth_khz: float = param(0.0, "kHz", "presets", "receiver band (noise)")
    source_level_db: float = param(200.0, "dB re 1 uPa @ 1 m", "design choice (imaging sonars 190-220)",
                                   "source level SL")
    directivity_db: float = param(0.0, "dB", "presets: 10 log10(41253 / (beam_h beam_v))",
                                  "receive directivity index DI")
    ts_beam_db: float = param(-15.0, "dB", "design choice (AUV hulls -10..-20 dB broadside)",
                              "target strength of a hull seen broadside")
    ts_end_db: float = param(-25.0, "dB", "design choice (10 dB below broadside)",
                             "target strength of a hull seen end-on")
    obstacle_ts_db: float = param(-5.0, "dB", "design choice (rock faces)", "target strength of an obstacle face")
    detect_threshold_db: float = param(10.0, "dB", "design choice", "detection threshold DT (P_d = 0.5)")
    detect_spread_db: float = param(2.0, "dB", "design choice", "width sigma_d of the detection curve")
    clutter_per_ping: float = param(-1.0, "1/ping", "presets", "mean false alarms per ping (-1 = preset)")
    range_sigma_m: float = param(0.0, "m", "presets (range resolution)", "range noise (1 sigma)")
    bearing_sigma_deg: float = param(0.0, "deg", "presets (beam / sqrt 12, angular resolution)",
                                     "bearing noise (1 sigma)")
    hull_length_m: float = param(5.3, "m", "Table 1 (L)", "length of a peer's hull (its angular extent)")
    sound_speed_mps: float = param(1500.0, "m/s", "nominal", "sound speed c (ping time 2R/c)")
    wind_mps: float = param(5.0, "m/s", "design choice", "wind speed of the ambient noise model")
    obstacle_rays: int = param(9, "-", "design choice", "fls: rays per ping cast against obstacles")

    def __post_init__(self) -> None:
        if self.kind not in SONAR_KINDS:
            raise ValueError(f"kind must be one of {list(SONAR_KINDS)}, got {self.kind!r}")
        if self.obstacles != "map":
            raise ValueError(f'obstacles must be "map" (obstacles only from returns is not built), '
                             f'got {self.obstacles!r}')
        for name in ("range_m", "beam_h_deg", "beam_v_deg", "sector_deg", "step_deg", "ping_interval_s",
                     "frequency_khz", "bandwidth_khz", "source_level_db", "directivity_db", "ts_beam_db",
                     "ts_end_db", "obstacle_ts_db", "detect_threshold_db", "detect_spread_db",
                     "clutter_per_ping", "range_sigma_m", "bearing_sigma_deg", "hull_length_m",
                     "sound_speed_mps", "wind_mps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        if self.kind == "none":
            return
        preset = PRESETS[self.kind]
        for name, value in preset.items():
            current = getattr(self, name)
            if (name == "clutter_per_ping" and current < 0) or (name != "clutter_per_ping" and current == 0):
                object.__setattr__(self, name, float(value))
        for name in ("range_m", "beam_h_deg", "beam_v_deg", "sector_deg", "frequency_khz", "bandwidth_khz",
                     "range_sigma_m", "bearing_sigma_deg", "sound_speed_mps", "detect_spread_db",
                     "hull_length_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("beam_h_deg", "sector_deg"):
            if getattr(self, name) > 360:
                raise ValueError(f"{name} ({getattr(self, name)} deg) is wider than 360 deg")
        if self.beam_v_deg > 180:
            raise ValueError(f"beam_v_deg ({self.beam_v_deg} deg) is wider than 180 deg")
        if self.beam_h_deg > self.sector_deg:
            raise ValueError(f"beam_h_deg ({self.beam_h_deg} deg) is wider than the sector ({self.sector_deg} deg)")
        if self.kind == "msis":
            if not self.step_deg > 0:
                raise ValueError(f"step_deg must be > 0 for a scanning sonar, got {self.step_deg!r}")
            if self.step_deg > self.sector_deg:
                raise ValueError(f"step_deg ({self.step_deg} deg) is larger than the sector "
                                 f"({self.sector_deg} deg)")
        if self.ping_interval_s < 0:
            raise ValueError(f"ping_interval_s must be >= 0 (0 = 2R/c), got {self.ping_interval_s!r}")
        if 0 < self.ping_interval_s < self.two_way_s - 1e-12:
            raise ValueError(f"ping_interval_s ({self.ping_interval_s} s) is shorter than the two-way travel "
                             f"time 2R/c = {self.two_way_s:.4g} s")
        if self.clutter_per_ping < 0:
            raise ValueError(f"clutter_per_ping must be >= 0, got {self.clutter_per_ping!r}")
        if not 1 <= self.obstacle_rays <= 256:
            raise ValueError(f"obstacle_rays must be in 1..256, got {self.obstacle_rays!r}")

    @property
    def enabled(self) -> bool:
        return self.kind != "none"

    @property
    def two_way_s(self) -> float:
        """2R/c: the shortest time between pings (s)."""
        return 2.0 * self.range_m / self.sound_speed_mps

    @property
    def interval_s(self) -> float:
        """The time between pings actually used (s)."""
        return self.ping_interval_s if self.ping_interval_s > 0 else self.two_way_s

    @property
    def turn_s(self) -> float:
        """msis: time for the head to cover its sector once (s); fls: one ping."""
        if self.kind != "msis":
            return self.interval_s
        return math.ceil(self.sector_deg / self.step_deg - 1e-9) * self.interval_s


def absorption_db_per_km(f_khz: float) -> float:
    """Absorption (dB/km) at ``f_khz`` (Thorp's formula, comms/acoustic/medium.py)."""
    from comms.acoustic.medium import thorp_db_per_km
    return thorp_db_per_km(f_khz)


def two_way_loss_db(r_m: float, f_khz: float) -> float:
    """``2 TL(R)``: two-way spherical spreading plus absorption (dB); R below 1 m counts as 1 m."""
    r = max(float(r_m), 1.0)
    return 2.0 * (20.0 * math.log10(r) + r / 1000.0 * absorption_db_per_km(f_khz))


def noise_level_db(p: SonarParams) -> float:
    """``NL``: ambient + thermal noise over the receiver band (dB re 1 uPa^2)."""
    from comms.acoustic.medium import band_noise_db
    return band_noise_db(p.frequency_khz * 1000.0, p.bandwidth_khz * 1000.0, wind_mps=p.wind_mps)


def hull_ts_db(p: SonarParams, aspect_rad: float) -> float:
    """Target strength of a hull at ``aspect_rad`` between its axis and the line of sight."""
    return p.ts_end_db + (p.ts_beam_db - p.ts_end_db) * abs(math.sin(aspect_rad))


def snr_db(p: SonarParams, r_m: float, ts_db: float, nl_db: float) -> float:
    """The active sonar equation ``SL - 2 TL + TS - (NL - DI)`` (dB)."""
    return p.source_level_db - two_way_loss_db(r_m, p.frequency_khz) + ts_db - (nl_db - p.directivity_db)


def p_detect(p: SonarParams, snr: float) -> float:
    """Probability of detection at ``snr`` dB: a logistic curve, 0.5 at the threshold DT."""
    z = (snr - p.detect_threshold_db) / p.detect_spread_db
    if z > 40:
        return 1.0
    if z < -40:
        return 0.0
    return 1.0 / (1.0 + math.exp(-z))

"""Acoustic modem presets: bit rate, frame size, carrier, band, source level, modulation.

``[channel] modem = "fsk80" | "psk1000" | "psk5000" | "ideal"`` picks one. ``ideal`` is the
project's original link (fixed delay + jitter, no airtime, no shared medium): it keeps today's
behaviour bit for bit and is not a physical modem.

Sources (checked in the published code/docs where the search tool reaches them):

- ``fsk80``: WHOI Micro-Modem rate 0, FH-FSK 80 bit/s in one 32-byte frame (Goby3 acomms
  driver rate table); carrier 22 kHz and 4 kHz band are ns-3 UAN's FH-FSK default mode
  (``UanPhyGen::GetDefaultModes``: FSK, 80 bit/s, 22000 Hz, 4000 Hz).
- ``psk1000``: 1000 bit/s in 64-byte frames, 24 kHz carrier with a 10 kHz band (muNet-AUVsim's
  modem; the Micro-Modem's PSK rates 1-2 carry up to 3 frames of 64 bytes).
- ``psk5000``: 5000 bit/s in 256-byte frames (Micro-Modem PSK rate 5: up to 8 frames of 256 bytes);
  carrier 25 kHz, band 5 kHz, QPSK: ns-3 UAN's "micromodem2" default mode.
- source level 190 dB re 1 uPa @ 1 m for all: ns-3 ``UanPhyGen`` attribute ``TxPower`` default
  (the Micro-Modem's power amplifier is specified at about 185-190 dB).
"""
from __future__ import annotations

import dataclasses
import math

from config.fields import param

MODULATIONS = ("fsk", "bpsk", "qpsk", "none")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ModemPreset:
    """One acoustic modem's physical-layer numbers."""

    name: str = param("ideal", "-", "-", "preset name")
    bit_rate_bps: float = param(math.inf, "bit/s", "-", "information bit rate (inf: no airtime)")
    frame_bytes: int = param(0, "bytes", "-", "payload bytes per frame (0: unlimited)")
    max_frames: int = param(1, "frames", "-", "frames per packet; a payload needing more is refused")
    carrier_hz: float = param(0.0, "Hz", "-", "carrier (centre) frequency")
    bandwidth_hz: float = param(0.0, "Hz", "-", "signal band, centred on the carrier")
    source_level_db: float = param(190.0, "dB re 1 uPa @ 1 m", "ns-3 UanPhyGen TxPower default",
                                   "acoustic source level")
    modulation: str = param("none", "-", "-", f"one of {MODULATIONS} (BER model)")
    source: str = param("", "-", "-", "where the numbers come from")

    def __post_init__(self) -> None:
        if self.modulation not in MODULATIONS:
            raise ValueError(f"modulation must be one of {MODULATIONS}, got {self.modulation!r}")
        if not self.bit_rate_bps > 0:
            raise ValueError(f"bit_rate_bps must be > 0, got {self.bit_rate_bps!r}")
        if self.physical:
            if self.frame_bytes < 1 or self.max_frames < 1:
                raise ValueError("a physical modem needs frame_bytes >= 1 and max_frames >= 1")
            if not (self.carrier_hz > 0 and 0 < self.bandwidth_hz < 2 * self.carrier_hz):
                raise ValueError("a physical modem needs carrier_hz > 0 and 0 < bandwidth_hz < 2 carrier_hz")
            if not math.isfinite(self.source_level_db):
                raise ValueError("source_level_db must be finite")

    @property
    def physical(self) -> bool:
        """False for ``ideal`` (infinite bit rate): the original link model is used."""
        return math.isfinite(self.bit_rate_bps)

    @property
    def max_payload_bytes(self) -> int:
        return self.frame_bytes * self.max_frames

    def n_frames(self, nbytes: int) -> int:
        """Frames a payload of ``nbytes`` needs: ``ceil(nbytes / frame_bytes)``; raises ValueError
        when that exceeds ``max_frames`` (the payload is refused)."""
        if nbytes < 1:
            raise ValueError("a frame carries at least one byte")
        n = -(-int(nbytes) // self.frame_bytes)
        if n > self.max_frames:
            raise ValueError(f"{nbytes} bytes need {n} frames of {self.frame_bytes} bytes; "
                             f"modem {self.name!r} carries at most {self.max_frames}")
        return n

    def airtime_s(self, nbytes: int) -> float:
        """Time on the water of a payload: ``8 nbytes / bit_rate`` (ns-3 ``UanPhyGen``: txdelay =
        size * 8 / rate). The payload is checked against the frame limit first."""
        if not self.physical:
            return 0.0
        self.n_frames(nbytes)
        return 8.0 * int(nbytes) / self.bit_rate_bps


PRESETS: dict[str, ModemPreset] = {
    "ideal": ModemPreset(name="ideal", source="the project's original channel (comms/channel.py)"),
    "fsk80": ModemPreset(
        name="fsk80", bit_rate_bps=80.0, frame_bytes=32, max_frames=1, carrier_hz=22000.0,
        bandwidth_hz=4000.0, modulation="fsk",
        source="WHOI Micro-Modem rate 0 (FH-FSK, 1 x 32-byte frame, Goby3 rate table); "
               "ns-3 UAN default FH-FSK mode (22 kHz, 4 kHz band)"),
    "psk1000": ModemPreset(
        name="psk1000", bit_rate_bps=1000.0, frame_bytes=64, max_frames=3, carrier_hz=24000.0,
        bandwidth_hz=10000.0, modulation="qpsk",
        source="muNet-AUVsim modem (1000 bit/s, 24 kHz, 10 kHz band); Micro-Modem PSK 64-byte frames"),
    "psk5000": ModemPreset(
        name="psk5000", bit_rate_bps=5000.0, frame_bytes=256, max_frames=8, carrier_hz=25000.0,
        bandwidth_hz=5000.0, modulation="qpsk",
        source="WHOI Micro-Modem PSK rate 5 (8 x 256-byte frames); ns-3 UAN default "
               "'micromodem2' QPSK mode (5000 bit/s, 25 kHz, 5 kHz band)"),
}


def preset(name: str) -> ModemPreset:
    """The preset called ``name``; ValueError listing the choices otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown modem {name!r}; choose from {sorted(PRESETS)}") from None

"""The compact acoustic payload: fixed-point frames whose bytes are what the modem puts on the water.

The medium charges airtime for ``len(bytes)``; the receiver gets the values *as quantized here*.
All integers big-endian. Values outside a field's range saturate to its end codes (never wrap).

Header byte (every frame)::

    bits 7-6  kind       1 = own-state report, 2 = poll request
    bit  5    has_intent (reports)
    bit  4    parking    (reports with intent)
    bits 3-0  layout version (1)

Own-state report, ``REPORT_BYTES`` = 25 (+ ``INTENT_BYTES`` = 6 with the intent block: 31,
one 32-byte ``fsk80`` frame)::

    off size field     code                                   resolution / range
    0   1    header
    1   1    sender    u8                                     vehicle id 0..255
    2   2    seq       u16, seq mod 65536                     unwrapped by the receiver
    4   2    t         u16, round(t / 0.05) mod 65536         0.05 s; unwrapped against the
                                                              receiver's clock (window 3276.8 s)
    6   3    x         i24, round(x / 0.01)                   1 cm, +-83.886 km
    9   3    y         i24                                    1 cm, +-83.886 km
    12  1    z         u8, round(z / 0.5)                     0.5 m, 0..127.5 m
    13  2    vx        i16, round(vx / 0.001)                 1 mm/s, +-32.767 m/s
    15  2    vy        i16
    17  2    heading   u16, round(psi / (2 pi) 65536) mod 65536   0.0055 deg
    19  2    speed     i16, mm/s                              surge speed
    21  1    sigma_x   u8 log code: sigma = 10**(c/32 - 3) m, CEILED (never under-reports),
    22  1    sigma_y   u8           1 mm .. 93 km, 7.5 % steps
    23  1    rho       i8, round(127 rho)                     x-y correlation of the position
    24  1    sigma_v   u8 log code (m/s)                      sqrt of the largest eigenvalue of the
                                                              2x2 velocity covariance
    intent block (has_intent):
    25  2    u_c       i16, mm/s                              commanded speed
    27  2    psi_c     u16, 2 pi / 65536                      commanded heading
    29  2    r_c       i16, round(r_c / 1e-4)                 1e-4 rad/s, +-3.2767 rad/s

Poll request, ``POLL_BYTES`` = 5: header, requester u8, target u8, t u16 (0.05 s).

The receiver reconstructs the peer covariance of ``[x, y, vx, vy]`` as
``blockdiag([[sx^2, rho sx sy], [rho sx sy, sy^2]], sv^2 I2)``.
"""
from __future__ import annotations

import math
import struct

import numpy as np

VERSION = 1
KIND_REPORT, KIND_POLL = 1, 2
KINDS = {"report": KIND_REPORT, "poll": KIND_POLL}
REPORT_BYTES = 25
INTENT_BYTES = 6
POLL_BYTES = 5
MAX_SENDER = 255

T_RES = 0.05                 # s
T_WRAP = 65536 * T_RES       # 3276.8 s
POS_RES = 0.01               # m
Z_RES = 0.5                  # m
VEL_RES = 0.001              # m/s
ANG_CODES = 65536
RATE_RES = 1e-4              # rad/s
SIGMA_STEPS_PER_DECADE = 32
SIGMA_MIN_EXP = -3           # sigma code 0 = 1e-3
SEQ_WRAP = 65536

_I24 = (-(1 << 23), (1 << 23) - 1)
_I16 = (-(1 << 15), (1 << 15) - 1)
_I8 = (-127, 127)


class PayloadError(ValueError):
    """A payload that cannot be encoded or decoded."""


def _sat(v: float, lo: int, hi: int) -> int:
    if not math.isfinite(v):
        raise PayloadError("non-finite value")
    return int(min(hi, max(lo, round(v))))


def _i24(v: float) -> bytes:
    return _sat(v / POS_RES, *_I24).to_bytes(3, "big", signed=True)


def _ang(a: float) -> int:
    if not math.isfinite(a):
        raise PayloadError("non-finite angle")
    return round((a % (2 * math.pi)) / (2 * math.pi) * ANG_CODES) % ANG_CODES


def _ang_value(c: int) -> float:
    """Angle of a code, wrapped to (-pi, pi]."""
    a = c * 2 * math.pi / ANG_CODES
    return a - 2 * math.pi if a > math.pi else a


def sigma_code(sigma: float) -> int:
    """Log code of a standard deviation, rounded UP (the receiver never gets a smaller sigma,
    except below 1e-3 and above the top code, where it saturates)."""
    if not math.isfinite(sigma) or sigma < 0:
        raise PayloadError(f"sigma must be finite and >= 0, got {sigma!r}")
    if sigma <= 10.0 ** SIGMA_MIN_EXP:
        return 0
    c = (math.log10(sigma) - SIGMA_MIN_EXP) * SIGMA_STEPS_PER_DECADE
    return int(min(255, math.ceil(c - 1e-9)))


def sigma_value(code: int) -> float:
    return 10.0 ** (code / SIGMA_STEPS_PER_DECADE + SIGMA_MIN_EXP)


def _header(kind: int, intent: bool = False, parking: bool = False) -> int:
    return (kind << 6) | (int(intent) << 5) | (int(parking) << 4) | VERSION


def _sender(v: int, name: str = "sender") -> int:
    if isinstance(v, bool) or not 0 <= int(v) <= MAX_SENDER:
        raise PayloadError(f"{name} must be in 0..{MAX_SENDER} for the acoustic payload, got {v!r}")
    return int(v)


def _t_code(t: float) -> int:
    if not math.isfinite(t) or t < 0:
        raise PayloadError("t must be finite and >= 0")
    return round(t / T_RES) % 65536


def frame_bytes(kind: str, intent: bool = False) -> int:
    """Bytes of a frame of ``kind`` ("report", with or without intent, or "poll")."""
    if kind == "report":
        return REPORT_BYTES + (INTENT_BYTES if intent else 0)
    if kind == "poll":
        return POLL_BYTES
    raise PayloadError(f"unknown frame kind {kind!r}")


def encode_report(*, sender: int, seq: int, t: float, pos, vel, heading: float, speed: float,
                  pos_cov, vel_var: float, intent: dict | None = None) -> bytes:
    """The own-state report. ``pos`` (x, y, z), ``vel`` (vx, vy) over ground, ``pos_cov`` the
    2x2 position covariance, ``vel_var`` the velocity variance (m^2/s^2); ``intent`` an optional
    ``{"u_c", "psi_c", "r_c", "parking"}``."""
    C = np.asarray(pos_cov, float).reshape(2, 2)
    sx, sy = math.sqrt(max(C[0, 0], 0.0)), math.sqrt(max(C[1, 1], 0.0))
    rho = float(C[0, 1]) / (sx * sy) if sx > 0 and sy > 0 else 0.0
    if not math.isfinite(rho):
        raise PayloadError("non-finite covariance")
    x, y, z = (float(v) for v in pos)
    head = _header(KIND_REPORT, intent is not None, bool(intent and intent.get("parking")))
    out = bytearray(struct.pack(">BBHH", head, _sender(sender), int(seq) % SEQ_WRAP, _t_code(t)))
    out += _i24(x) + _i24(y)
    out += struct.pack(">B", _sat(z / Z_RES, 0, 255))
    out += struct.pack(">hhHh", _sat(vel[0] / VEL_RES, *_I16), _sat(vel[1] / VEL_RES, *_I16),
                       _ang(heading), _sat(speed / VEL_RES, *_I16))
    out += struct.pack(">BBbB", sigma_code(sx), sigma_code(sy), _sat(127 * max(-1.0, min(1.0, rho)), *_I8),
                       sigma_code(math.sqrt(max(float(vel_var), 0.0))))
    if intent is not None:
        out += struct.pack(">hHh", _sat(intent["u_c"] / VEL_RES, *_I16), _ang(intent["psi_c"]),
                           _sat(intent["r_c"] / RATE_RES, *_I16))
    assert len(out) == frame_bytes("report", intent is not None)
    return bytes(out)


def encode_poll(*, requester: int, target: int, t: float) -> bytes:
    """A short poll request: ``requester`` asks ``target`` for a report."""
    return struct.pack(">BBBH", _header(KIND_POLL), _sender(requester, "requester"),
                       _sender(target, "target"), _t_code(t))


def kind_of(data: bytes) -> str:
    """``"report"`` / ``"poll"`` from the header byte; PayloadError otherwise."""
    if not data:
        raise PayloadError("empty payload")
    k, version = data[0] >> 6, data[0] & 0x0F
    if version != VERSION:
        raise PayloadError(f"payload layout version {version} != {VERSION}")
    for name, code in KINDS.items():
        if code == k:
            return name
    raise PayloadError(f"unknown payload kind {k}")


def unwrap_time(t_code_value: float, t_now: float) -> float:
    """The time at or before ``t_now`` whose value modulo ``T_WRAP`` is ``t_code_value``."""
    n = math.floor((t_now - t_code_value) / T_WRAP + 1e-9)
    return n * T_WRAP + t_code_value


def unwrap_seq(seq16: int, last: int | None) -> int:
    """The full sequence number: the first value > ``last`` congruent to ``seq16`` mod 65536
    (``seq16`` itself, at least 1, when nothing was heard before)."""
    if last is None:
        return seq16 if seq16 > 0 else SEQ_WRAP
    step = (seq16 - last) % SEQ_WRAP
    return last + (step if step else SEQ_WRAP)


def decode_report(data: bytes, t_now: float | None = None) -> dict:
    """The quantized values of a report. With ``t_now`` the time is unwrapped against it
    (``t``); ``t_mod`` is always the time modulo ``T_WRAP``."""
    data = bytes(data)
    if kind_of(data) != "report":
        raise PayloadError("not a report")
    has_intent, parking = bool(data[0] & 0x20), bool(data[0] & 0x10)
    if len(data) != frame_bytes("report", has_intent):
        raise PayloadError(f"report of {len(data)} bytes, expected {frame_bytes('report', has_intent)}")
    _, sender, seq16, tc = struct.unpack_from(">BBHH", data, 0)
    x = int.from_bytes(data[6:9], "big", signed=True) * POS_RES
    y = int.from_bytes(data[9:12], "big", signed=True) * POS_RES
    z = data[12] * Z_RES
    vx, vy, hc, sp = struct.unpack_from(">hhHh", data, 13)
    csx, csy, crho, csv = struct.unpack_from(">BBbB", data, 21)
    sx, sy, rho, sv = sigma_value(csx), sigma_value(csy), crho / 127.0, sigma_value(csv)
    t_mod = tc * T_RES
    out = {
        "kind": "report", "sender": sender, "seq16": seq16, "t_mod": t_mod,
        "t": unwrap_time(t_mod, t_now) if t_now is not None else t_mod,
        "pos": (x, y, z), "vel": (vx * VEL_RES, vy * VEL_RES), "heading": _ang_value(hc),
        "speed": sp * VEL_RES, "sigma_x": sx, "sigma_y": sy, "rho": rho, "sigma_v": sv,
        "pos_cov": ((sx * sx, rho * sx * sy), (rho * sx * sy, sy * sy)), "vel_var": sv * sv,
        "intent": None,
    }
    if has_intent:
        uc, pc, rc = struct.unpack_from(">hHh", data, REPORT_BYTES)
        out["intent"] = {"u_c": uc * VEL_RES, "psi_c": _ang_value(pc), "r_c": rc * RATE_RES,
                         "parking": parking}
    return out


def decode_poll(data: bytes, t_now: float | None = None) -> dict:
    data = bytes(data)
    if kind_of(data) != "poll" or len(data) != POLL_BYTES:
        raise PayloadError("not a poll request")
    _, req, tgt, tc = struct.unpack(">BBBH", data)
    t_mod = tc * T_RES
    return {"kind": "poll", "requester": req, "target": tgt, "t_mod": t_mod,
            "t": unwrap_time(t_mod, t_now) if t_now is not None else t_mod}


def decode(data: bytes, t_now: float | None = None) -> dict:
    """Decode any frame by its header kind."""
    return decode_report(data, t_now) if kind_of(data) == "report" else decode_poll(data, t_now)


def peer_state_cov(rep: dict) -> tuple[np.ndarray, np.ndarray]:
    """``[x, y, vx, vy]`` and its 4x4 covariance from a decoded report."""
    state = np.array([rep["pos"][0], rep["pos"][1], rep["vel"][0], rep["vel"][1]], float)
    cov = np.zeros((4, 4))
    cov[:2, :2] = np.asarray(rep["pos_cov"], float)
    cov[2, 2] = cov[3, 3] = rep["vel_var"]
    return state, cov

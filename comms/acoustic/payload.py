"""The compact acoustic payload: fixed-point frames whose bytes are what the modem puts on the water.

The medium charges airtime for ``len(bytes)``; the receiver gets the values *as quantized here*.
All integers big-endian. Values outside a field's range saturate to its end codes (never wrap).

Two report layouts (``[channel] report_layout``), told apart by the header's version field:
``"compact"`` (version 2, the default: bit-packed, 15 bytes, 18 with intent) and ``"wide"``
(version 1: byte-aligned, 25 bytes, 31 with intent; the layout of issue 12's first experiment).
On ``fsk80`` a TDMA slot holds the report's airtime, so the layout sets the cycle: 3.6 s slots and a
14.4 s cycle with the wide intent report, 2.3 s and 9.2 s with the compact one (README: the
experiment shows this is what decides Simulation 1 over fsk80).

Header byte (every frame)::

    bits 7-6  kind       1 = own-state report, 2 = poll request
    bit  5    has_intent (reports)
    bit  4    parking    (reports with intent)
    bits 3-0  layout version (1 = wide, 2 = compact; polls are always version 1)

Compact own-state report (version 2), ``COMPACT_REPORT_BYTES`` = 15 (+ intent: 18), one bit stream,
most significant bit first, fields in this order, zero bits padding the last byte::

    bits  field     code                                      resolution / range
    8     header
    8     sender    u8                                        vehicle id 0..255
    8     seq       seq mod 256                               unwrapped by the receiver
    14    t         round(t / 0.05) mod 16384                 0.05 s; unwrapped against the
                                                              receiver's clock (window 819.2 s)
    17    x         round(x / 0.1) mod 131072                 0.1 m; unwrapped against the
    17    y                                                   receiver's own position estimate:
                                                              exact for peers within 6553.6 m
                                                              (the scenario keeps range_m below)
    8     z         u8, round(z / 0.5)                        0.5 m, 0..127.5 m
    12    vx        signed, round(vx / 0.001)                 1 mm/s, +-2.047 m/s (saturates)
    12    vy
    6     sigma_p   log code: sigma = 10**(c/12 - 2) m, CEILED   1 cm .. 1.78 km, 21 % steps;
                    sqrt of the largest eigenvalue of the 2x2 position covariance
                    (an isotropic bound: never under-reports)
    6     sigma_v   same code (m/s), of the 2x2 velocity covariance
    intent block (has_intent), 28 bits:
    10    u_c       signed, round(u_c / 0.004)                4 mm/s, +-2.044 m/s
    10    psi_c     round(psi_c / (2 pi) 1024) mod 1024       0.35 deg
    8     r_c       signed, round(r_c / 0.001)                1e-3 rad/s, +-0.127 rad/s

No heading or speed field: the receiver takes the speed and course over ground from (vx, vy)
(the intent predictor's track starts from them; ``heading`` / ``speed`` in the decoded report).

Wide own-state report (version 1), ``REPORT_BYTES`` = 25 (+ ``INTENT_BYTES`` = 6 with the intent
block: 31, one 32-byte ``fsk80`` frame)::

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

VERSION = 1                  # the wide report layout, and every poll request
VERSION_COMPACT = 2          # the compact (bit-packed) report layout
LAYOUTS = ("compact", "wide")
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

# compact layout (version 2): bits per field and resolutions (module docstring)
COMPACT_REPORT_BYTES = 15
COMPACT_INTENT_BYTES = 3     # 18 with the intent block
C_SEQ_BITS = 8
C_T_BITS = 14
C_T_WRAP = (1 << C_T_BITS) * T_RES           # 819.2 s
C_POS_BITS = 17
C_POS_RES = 0.1                              # m
C_POS_WRAP = (1 << C_POS_BITS) * C_POS_RES   # 13107.2 m: exact for peers within half of it
C_VEL_BITS = 12                              # at VEL_RES: +-2.047 m/s
C_SIGMA_BITS = 6
C_SIGMA_STEPS_PER_DECADE = 12
C_SIGMA_MIN_EXP = -2                         # code 0 = 1 cm (or 1 cm/s)
C_UC_BITS, C_UC_RES = 10, 0.004              # m/s
C_PSI_BITS = 10
C_RC_BITS, C_RC_RES = 8, 1e-3                # rad/s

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


def sigma_code(sigma: float, steps: int = SIGMA_STEPS_PER_DECADE, min_exp: int = SIGMA_MIN_EXP,
               top: int = 255) -> int:
    """Log code of a standard deviation, rounded UP (the receiver never gets a smaller sigma,
    except below ``10**min_exp`` and above the top code, where it saturates)."""
    if not math.isfinite(sigma) or sigma < 0:
        raise PayloadError(f"sigma must be finite and >= 0, got {sigma!r}")
    if sigma <= 10.0 ** min_exp:
        return 0
    c = (math.log10(sigma) - min_exp) * steps
    return int(min(top, math.ceil(c - 1e-9)))


def sigma_value(code: int, steps: int = SIGMA_STEPS_PER_DECADE, min_exp: int = SIGMA_MIN_EXP) -> float:
    return 10.0 ** (code / steps + min_exp)


def _c_sigma_code(sigma: float) -> int:
    return sigma_code(sigma, C_SIGMA_STEPS_PER_DECADE, C_SIGMA_MIN_EXP, (1 << C_SIGMA_BITS) - 1)


def _c_sigma_value(code: int) -> float:
    return sigma_value(code, C_SIGMA_STEPS_PER_DECADE, C_SIGMA_MIN_EXP)


class _BitWriter:
    """Fields appended most significant bit first; :meth:`bytes` pads the last byte with zeros."""

    def __init__(self) -> None:
        self.value = 0
        self.nbits = 0

    def put(self, code: int, bits: int) -> None:
        assert 0 <= code < (1 << bits), (code, bits)
        self.value = (self.value << bits) | code
        self.nbits += bits

    def put_signed(self, v: float, bits: int) -> None:
        """Two's complement of ``round(v)``, saturated to the field's range (never wraps)."""
        self.put(_sat(v, -(1 << (bits - 1)), (1 << (bits - 1)) - 1) % (1 << bits), bits)

    def bytes(self) -> bytes:
        pad = -self.nbits % 8
        return (self.value << pad).to_bytes((self.nbits + pad) // 8, "big")


class _BitReader:
    def __init__(self, data: bytes) -> None:
        self.value = int.from_bytes(data, "big")
        self.left = 8 * len(data)

    def get(self, bits: int) -> int:
        self.left -= bits
        return (self.value >> self.left) & ((1 << bits) - 1)

    def get_signed(self, bits: int) -> int:
        c = self.get(bits)
        return c - (1 << bits) if c >= 1 << (bits - 1) else c


def unwrap_position(code: int, ref: float, bits: int = C_POS_BITS, res: float = C_POS_RES) -> float:
    """The position ``n res`` with ``n`` congruent to ``code`` modulo ``2**bits`` nearest to ``ref``
    (the receiver's own position estimate); integer arithmetic, so the value is ``n * res``."""
    wrap = 1 << bits
    n = code + round((ref / res - code) / wrap) * wrap
    return n * res


def _header(kind: int, intent: bool = False, parking: bool = False, version: int = VERSION) -> int:
    return (kind << 6) | (int(intent) << 5) | (int(parking) << 4) | version


def _sender(v: int, name: str = "sender") -> int:
    if isinstance(v, bool) or not 0 <= int(v) <= MAX_SENDER:
        raise PayloadError(f"{name} must be in 0..{MAX_SENDER} for the acoustic payload, got {v!r}")
    return int(v)


def _t_code(t: float) -> int:
    if not math.isfinite(t) or t < 0:
        raise PayloadError("t must be finite and >= 0")
    return round(t / T_RES) % 65536


def _layout(layout: str) -> str:
    if layout not in LAYOUTS:
        raise PayloadError(f"report layout must be one of {list(LAYOUTS)}, got {layout!r}")
    return layout


def frame_bytes(kind: str, intent: bool = False, layout: str = "compact") -> int:
    """Bytes of a frame of ``kind`` ("report", with or without intent, in ``layout``, or "poll")."""
    if kind == "report":
        if _layout(layout) == "compact":
            return COMPACT_REPORT_BYTES + (COMPACT_INTENT_BYTES if intent else 0)
        return REPORT_BYTES + (INTENT_BYTES if intent else 0)
    if kind == "poll":
        return POLL_BYTES
    raise PayloadError(f"unknown frame kind {kind!r}")


def encode_report(*, sender: int, seq: int, t: float, pos, vel, heading: float, speed: float,
                  pos_cov, vel_var: float, intent: dict | None = None, layout: str = "compact") -> bytes:
    """The own-state report. ``pos`` (x, y, z), ``vel`` (vx, vy) over ground, ``pos_cov`` the
    2x2 position covariance, ``vel_var`` the velocity variance (m^2/s^2); ``intent`` an optional
    ``{"u_c", "psi_c", "r_c", "parking"}``. ``layout``: "compact" (heading and speed are not
    sent: the receiver derives them from the velocity) or "wide"."""
    if _layout(layout) == "compact":
        return _encode_compact(sender=sender, seq=seq, t=t, pos=pos, vel=vel, pos_cov=pos_cov,
                               vel_var=vel_var, intent=intent)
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
    assert len(out) == frame_bytes("report", intent is not None, "wide")
    return bytes(out)


def _encode_compact(*, sender: int, seq: int, t: float, pos, vel, pos_cov, vel_var: float,
                    intent: dict | None) -> bytes:
    C = np.asarray(pos_cov, float).reshape(2, 2)
    if not np.all(np.isfinite(C)):
        raise PayloadError("non-finite covariance")
    sigma_p = math.sqrt(max(float(np.linalg.eigvalsh(0.5 * (C + C.T))[-1]), 0.0))
    x, y, z = (float(v) for v in pos)
    for v in (x, y, z, float(vel[0]), float(vel[1])):
        if not math.isfinite(v):
            raise PayloadError("non-finite value")
    w = _BitWriter()
    w.put(_header(KIND_REPORT, intent is not None, bool(intent and intent.get("parking")), VERSION_COMPACT), 8)
    w.put(_sender(sender), 8)
    w.put(int(seq) % (1 << C_SEQ_BITS), C_SEQ_BITS)
    w.put(_t_code(t) % (1 << C_T_BITS), C_T_BITS)
    w.put(round(x / C_POS_RES) % (1 << C_POS_BITS), C_POS_BITS)
    w.put(round(y / C_POS_RES) % (1 << C_POS_BITS), C_POS_BITS)
    w.put(_sat(z / Z_RES, 0, 255), 8)
    w.put_signed(vel[0] / VEL_RES, C_VEL_BITS)
    w.put_signed(vel[1] / VEL_RES, C_VEL_BITS)
    w.put(_c_sigma_code(sigma_p), C_SIGMA_BITS)
    w.put(_c_sigma_code(math.sqrt(max(float(vel_var), 0.0))), C_SIGMA_BITS)
    if intent is not None:
        w.put_signed(intent["u_c"] / C_UC_RES, C_UC_BITS)
        w.put(round((_ang(intent["psi_c"]) / ANG_CODES) * (1 << C_PSI_BITS)) % (1 << C_PSI_BITS), C_PSI_BITS)
        w.put_signed(intent["r_c"] / C_RC_RES, C_RC_BITS)
    out = w.bytes()
    assert len(out) == frame_bytes("report", intent is not None, "compact")
    return out


def encode_poll(*, requester: int, target: int, t: float) -> bytes:
    """A short poll request: ``requester`` asks ``target`` for a report."""
    return struct.pack(">BBBH", _header(KIND_POLL), _sender(requester, "requester"),
                       _sender(target, "target"), _t_code(t))


def kind_of(data: bytes) -> str:
    """``"report"`` / ``"poll"`` from the header byte; PayloadError otherwise."""
    if not data:
        raise PayloadError("empty payload")
    k, version = data[0] >> 6, data[0] & 0x0F
    if version not in (VERSION, VERSION_COMPACT) or (k == KIND_POLL and version != VERSION):
        raise PayloadError(f"payload layout version {version} is not one of {VERSION}, {VERSION_COMPACT}")
    for name, code in KINDS.items():
        if code == k:
            return name
    raise PayloadError(f"unknown payload kind {k}")


def unwrap_time(t_code_value: float, t_now: float, wrap: float = T_WRAP) -> float:
    """The time at or before ``t_now`` whose value modulo ``wrap`` is ``t_code_value``."""
    n = math.floor((t_now - t_code_value) / wrap + 1e-9)
    return n * wrap + t_code_value


def unwrap_seq(seq_mod: int, last: int | None, wrap: int = SEQ_WRAP) -> int:
    """The full sequence number: the first value > ``last`` congruent to ``seq_mod`` mod ``wrap``
    (``seq_mod`` itself, at least 1, when nothing was heard before)."""
    if last is None:
        return seq_mod if seq_mod > 0 else wrap
    step = (seq_mod - last) % wrap
    return last + (step if step else wrap)


def decode_report(data: bytes, t_now: float | None = None, ref_xy=None) -> dict:
    """The quantized values of a report (either layout, from its header). With ``t_now`` the time
    is unwrapped against it (``t``); ``t_mod`` is always the time modulo the layout's window.
    A compact report's position is unwrapped against ``ref_xy`` (the receiver's own position
    estimate; (0, 0) when not given). ``seq_mod`` / ``seq_wrap``: the sequence number as sent."""
    data = bytes(data)
    if kind_of(data) != "report":
        raise PayloadError("not a report")
    has_intent, parking = bool(data[0] & 0x20), bool(data[0] & 0x10)
    layout = "compact" if data[0] & 0x0F == VERSION_COMPACT else "wide"
    if len(data) != frame_bytes("report", has_intent, layout):
        raise PayloadError(f"{layout} report of {len(data)} bytes, expected "
                           f"{frame_bytes('report', has_intent, layout)}")
    if layout == "compact":
        return _decode_compact(data, has_intent, parking, t_now, ref_xy)
    _, sender, seq16, tc = struct.unpack_from(">BBHH", data, 0)
    x = int.from_bytes(data[6:9], "big", signed=True) * POS_RES
    y = int.from_bytes(data[9:12], "big", signed=True) * POS_RES
    z = data[12] * Z_RES
    vx, vy, hc, sp = struct.unpack_from(">hhHh", data, 13)
    csx, csy, crho, csv = struct.unpack_from(">BBbB", data, 21)
    sx, sy, rho, sv = sigma_value(csx), sigma_value(csy), crho / 127.0, sigma_value(csv)
    t_mod = tc * T_RES
    out = {
        "kind": "report", "layout": "wide", "sender": sender, "seq_mod": seq16, "seq_wrap": SEQ_WRAP,
        "t_mod": t_mod,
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


def _decode_compact(data: bytes, has_intent: bool, parking: bool, t_now: float | None, ref_xy) -> dict:
    r = _BitReader(data)
    r.get(8)                                            # header (read by the caller)
    sender, seq_mod, tc = r.get(8), r.get(C_SEQ_BITS), r.get(C_T_BITS)
    rx, ry = (0.0, 0.0) if ref_xy is None else (float(ref_xy[0]), float(ref_xy[1]))
    x = unwrap_position(r.get(C_POS_BITS), rx)
    y = unwrap_position(r.get(C_POS_BITS), ry)
    z = r.get(8) * Z_RES
    vx, vy = r.get_signed(C_VEL_BITS) * VEL_RES, r.get_signed(C_VEL_BITS) * VEL_RES
    sp, sv = _c_sigma_value(r.get(C_SIGMA_BITS)), _c_sigma_value(r.get(C_SIGMA_BITS))
    t_mod = tc * T_RES
    out = {
        "kind": "report", "layout": "compact", "sender": sender, "seq_mod": seq_mod,
        "seq_wrap": 1 << C_SEQ_BITS, "t_mod": t_mod,
        "t": unwrap_time(t_mod, t_now, C_T_WRAP) if t_now is not None else t_mod,
        "pos": (x, y, z), "vel": (vx, vy),
        # course and speed over ground stand for heading and speed (not sent)
        "heading": math.atan2(vy, vx), "speed": math.hypot(vx, vy),   # atan2(0, 0) = 0
        "sigma_x": sp, "sigma_y": sp, "rho": 0.0, "sigma_v": sv,
        "pos_cov": ((sp * sp, 0.0), (0.0, sp * sp)), "vel_var": sv * sv, "intent": None,
    }
    if has_intent:
        uc, pc, rc = r.get_signed(C_UC_BITS), r.get(C_PSI_BITS), r.get_signed(C_RC_BITS)
        psi = pc * 2 * math.pi / (1 << C_PSI_BITS)
        out["intent"] = {"u_c": uc * C_UC_RES, "psi_c": psi - 2 * math.pi if psi > math.pi else psi,
                         "r_c": rc * C_RC_RES, "parking": parking}
    return out


def decode_poll(data: bytes, t_now: float | None = None) -> dict:
    data = bytes(data)
    if kind_of(data) != "poll" or len(data) != POLL_BYTES:
        raise PayloadError("not a poll request")
    _, req, tgt, tc = struct.unpack(">BBBH", data)
    t_mod = tc * T_RES
    return {"kind": "poll", "requester": req, "target": tgt, "t_mod": t_mod,
            "t": unwrap_time(t_mod, t_now) if t_now is not None else t_mod}


def decode(data: bytes, t_now: float | None = None, ref_xy=None) -> dict:
    """Decode any frame by its header kind (``ref_xy``: see :func:`decode_report`)."""
    return decode_report(data, t_now, ref_xy) if kind_of(data) == "report" else decode_poll(data, t_now)


def peer_state_cov(rep: dict) -> tuple[np.ndarray, np.ndarray]:
    """``[x, y, vx, vy]`` and its 4x4 covariance from a decoded report."""
    state = np.array([rep["pos"][0], rep["pos"][1], rep["vel"][0], rep["vel"][1]], float)
    cov = np.zeros((4, 4))
    cov[:2, :2] = np.asarray(rep["pos_cov"], float)
    cov[2, 2] = cov[3, 3] = rep["vel_var"]
    return state, cov

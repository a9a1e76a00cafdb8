"""What a run's status is, from the world's summary: the one rule both runners apply.

``completed`` only when the stop condition was reached (all live vehicles settled, or the time
limit) with at least one vehicle alive; ``failed`` otherwise (no vehicles alive, the world failed,
a start-up failure), always with a one-line reason; ``interrupted (SIGNAL)`` when the user stopped
it. ``auvfleet run`` exits 0, 1 and 130 for these (2 is bad input, refused before anything starts).
"""
from __future__ import annotations

import signal

STOP_CONDITIONS = ("settled", "time limit")
EXIT_CODES = {"completed": 0, "failed": 1, "interrupted": 130}


def outcome(summary: dict, *, error: str | None = None, interrupted: str | None = None) -> tuple[str, str]:
    """(status, reason) of a run."""
    if interrupted:
        return f"interrupted ({interrupted})", f"stopped by {interrupted}"
    if error:
        return "failed", error
    stop = summary.get("stop_reason")
    alive = summary.get("alive") or []
    if stop in STOP_CONDITIONS and alive:
        return "completed", str(stop)
    if stop == "no vehicles alive" or (stop in STOP_CONDITIONS and not alive):
        return "failed", "no vehicles alive"
    return "failed", str(summary.get("exit_reason") or "the world ended before a stop condition")


def exit_code(status: str) -> int:
    return EXIT_CODES.get(status.split(" ", 1)[0], 1)


def describe_exit(code: int | None) -> str:
    """``"exit 3"``, ``"killed by SIGKILL"``, ``"still running"``."""
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit {code}"


def death_lines(summary: dict, exit_codes: dict, said: dict) -> list[dict]:
    """One record per vehicle that died: world's view (t, reason), its exit, its own last words."""
    out = []
    for vid, d in sorted((summary.get("dead") or {}).items(), key=lambda kv: int(kv[0])):
        name = f"vehicle-{vid}"
        out.append({"vehicle": int(vid), "t": d.get("t"), "reason": d.get("reason"),
                    "exit": describe_exit(exit_codes.get(name)), "said": said.get(name, "")})
    return out


def death_line(d: dict) -> str:
    t = d.get("t")
    when = f"t = {t:.1f} s" if isinstance(t, (int, float)) else "an unknown time"
    said = f"; it said: {d['said']}" if d.get("said") else ""
    return f"vehicle {d['vehicle']} died at {when}: {d['reason']} ({d['exit']}){said}"

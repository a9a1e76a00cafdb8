"""Small zenoh helpers shared by the process shells: opening, mail queue, publishers, readiness.

Handlers are chosen on purpose: every subscriber uses a *callback* that only puts the raw sample
into one thread-safe :class:`Mailbox` (no decoding, no zenoh calls, never blocks), so each shell
has exactly one thread that decodes and acts on mail, in arrival order.
"""
from __future__ import annotations

import queue
import signal
import time
from dataclasses import dataclass

import zenoh


@dataclass(frozen=True)
class Mail:
    tag: str          # which subscription it came from
    key: str
    payload: bytes
    delete: bool      # liveliness DELETE / sample of kind DELETE


class Mailbox:
    def __init__(self) -> None:
        self.q: queue.Queue[Mail] = queue.Queue()

    def callback(self, tag: str):
        q = self.q

        def on_sample(sample) -> None:
            try:
                q.put(Mail(tag, str(sample.key_expr), sample.payload.to_bytes(),
                           sample.kind == zenoh.SampleKind.DELETE))
            except Exception:   # never raise into zenoh's thread
                pass
        return on_sample

    def post(self, tag: str, key: str = "", payload: bytes = b"") -> None:
        """Mail from this process itself (signals, timers)."""
        self.q.put(Mail(tag, key, payload, False))

    def get(self, timeout: float) -> Mail | None:
        try:
            return self.q.get(timeout=max(0.0, timeout))
        except queue.Empty:
            return None


def open_session(config: zenoh.Config, *, retry_s: float = 0.0) -> zenoh.Session:
    """``zenoh.open`` that retries for up to ``retry_s`` (a client's open fails while its router is down)."""
    deadline = time.monotonic() + retry_s
    delay = 0.05
    while True:
        try:
            return zenoh.open(config)
        except Exception:
            if time.monotonic() >= deadline:
                raise
            time.sleep(delay)
            delay = min(0.5, delay * 1.5)


def declare_publisher(session: zenoh.Session, key: str):
    """Lockstep traffic: reliable, BLOCK congestion control (DROP would lose messages silently)."""
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                     reliability=zenoh.Reliability.RELIABLE)


def declare_monitor_publisher(session: zenoh.Session, key: str):
    """Monitor traffic for viewers: best effort, DROP congestion control, low priority, so that a
    slow subscriber loses samples instead of back-pressuring the publisher."""
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.DROP,
                                     reliability=zenoh.Reliability.BEST_EFFORT,
                                     priority=zenoh.Priority.DATA_LOW)


def has_subscribers(publisher) -> bool:
    """Whether some subscriber matches ``publisher`` now (zenoh's matching status, well under a
    microsecond): monitor publishers skip building a record nobody would receive."""
    try:
        return bool(publisher.matching_status.matching)
    except Exception:   # a session closing under us: publish as before
        return True


def wait_matching(publishers, timeout_s: float) -> bool:
    """Wait until every publisher has a matching subscriber (test ``.matching``, not truthiness)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.matching_status.matching for p in publishers):
            return True
        time.sleep(0.005)
    return all(p.matching_status.matching for p in publishers)


def signals_to_mail(mailbox: Mailbox) -> None:
    """SIGTERM and SIGINT become ``signal`` mail, so the shell's one thread shuts down in order."""
    def on_signal(signum, _frame):
        mailbox.post("signal", signal.Signals(signum).name)
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

"""A zenoh router the ROS 2 tests start themselves on a free loopback port (never 7447, which a
real ROS 2 router may hold), and a subscriber that records samples with their attachments."""
from __future__ import annotations

import json
import socket
import threading

import zenoh


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _config(mode: str, endpoint: str) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("listen/endpoints" if mode == "router" else "connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


class TestRouter:
    __test__ = False

    def __init__(self) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.session = zenoh.open(_config("router", self.endpoint))

    def close(self) -> None:
        self.session.close()


class Recorder:
    """A client of the router subscribed to ``key``; ``samples`` holds (key, payload, attachment)."""

    def __init__(self, endpoint: str, key: str = "0/**") -> None:
        self.session = zenoh.open(_config("client", endpoint))
        self.samples: list[tuple[str, bytes, bytes | None]] = []
        self.cond = threading.Condition()
        self.sub = self.session.declare_subscriber(key, self._cb)

    def _cb(self, sample) -> None:
        att = sample.attachment.to_bytes() if sample.attachment is not None else None
        with self.cond:
            self.samples.append((str(sample.key_expr), sample.payload.to_bytes(), att))
            self.cond.notify_all()

    def wait_for(self, pred, timeout_s: float) -> bool:
        with self.cond:
            return self.cond.wait_for(lambda: pred(self.samples), timeout=timeout_s)

    def tokens(self, key: str = "@ros2_lv/**", timeout_s: float = 5.0) -> list[str]:
        replies = self.session.liveliness().get(key, timeout=timeout_s)
        return sorted(str(r.ok.key_expr) for r in replies if r.ok is not None)

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()

"""The one process-shell base (the CMOOSApp analogue) of the vehicle and the world processes.

A shell owns: the zenoh session (opened in ``with``, so it is always closed), its subscriptions (each
a callback that only drops the raw sample into one :class:`~comms.session.Mailbox`), the one
:class:`~comms.inbox.Inbox` that validates mail, SIGTERM/SIGINT as mail, the exit reason and code,
the monitor publishers (best effort) and the process log, which is closed on every exit path.

Subclasses implement the hooks :meth:`on_startup` (declare subscriptions and publishers, readiness),
:meth:`on_new_mail` (one mail at a time, in arrival order) and :meth:`iterate` (act once what a step
depends on has arrived), and optionally :meth:`main_loop` and :meth:`on_exit`.

Exit reasons have a fixed priority (:data:`EXIT_PRIORITY`): when several causes are pending at
once (a woken, frozen vehicle holds both a SIGTERM and the world's liveliness DELETE), the shell
settles briefly, reads what is already queued and exits with the highest-priority cause, so the
outcome does not depend on which mail the OS delivered first.
"""
from __future__ import annotations

import sys
import time
from typing import Any

from comms.inbox import Inbox
from comms.monitor import member_zid
from comms.runlog import LogWriter
from comms.session import (Mail, Mailbox, declare_monitor_publisher, declare_publisher, open_session,
                           signals_to_mail)
from comms.zenoh_config import build_config

# exit kinds: (code, priority); a higher priority wins when several are pending together
EXIT_PRIORITY: dict[str, tuple[int, int]] = {
    "stop": (0, 50),            # the world said stop (or the run ended normally)
    "signal": (0, 40),          # SIGTERM / SIGINT from the supervisor or the user
    "world died": (3, 30),      # the world's liveliness token vanished
    "no mail": (4, 20),         # nothing from the world for a long time
    "error": (1, 10),           # an exception in the shell or the model
}
SETTLE_S = 0.2   # how long a shell keeps reading mail after the first exit cause


class ProcessShell:
    """Base of the process shells. ``role`` is "vehicle" or "world"; ``ident`` the vehicle id (0 for
    the world); ``zenoh_role`` "client" or "router"; ``members`` the zenoh ids admitted to the fleet
    keys (router only)."""

    role = "process"

    def __init__(self, *, zenoh_params, endpoint: str, run_id: str, secret: bytes | None,
                 log: LogWriter, ident: int, zenoh_role: str, connect_s: float = 0.0) -> None:
        self.zenoh_params = zenoh_params
        self.endpoint = endpoint
        self.run_id = run_id
        self.secret = secret
        self.log = log
        self.ident = ident
        self.zenoh_role = zenoh_role
        self.connect_s = connect_s
        self.mail = Mailbox()
        self.inbox = Inbox(secret)
        self.subs: list[Any] = []
        self.session: Any = None
        self.exit_kind: str | None = None
        self.exit_reason: str | None = None
        self.exit_code = 0

    # -- helpers for subclasses --------------------------------------------------------------
    def subscribe(self, key: str, tag: str) -> None:
        self.subs.append(self.session.declare_subscriber(key, self.mail.callback(tag)))

    def subscribe_liveliness(self, key: str, tag: str) -> None:
        self.subs.append(self.session.liveliness().declare_subscriber(key, self.mail.callback(tag),
                                                                      history=True))

    def publisher(self, key: str):
        """A lockstep (reliable, BLOCK) publisher on a fleet key."""
        return declare_publisher(self.session, key)

    def monitor_publisher(self, key: str):
        """A best-effort (DROP) publisher on a monitor key: a slow viewer loses samples, not time."""
        return declare_monitor_publisher(self.session, key)

    def request_exit(self, kind: str, detail: str = "") -> None:
        """Ask the shell to exit; among causes pending together the highest priority wins."""
        code, prio = EXIT_PRIORITY[kind]
        if self.exit_kind is not None and EXIT_PRIORITY[self.exit_kind][1] >= prio:
            return
        self.exit_kind, self.exit_code = kind, code
        self.exit_reason = f"{kind}: {detail}" if detail and kind != "signal" else \
            (f"signal {detail}" if kind == "signal" else kind)

    def members(self) -> list[str] | None:
        """Zenoh ids admitted to the fleet keys (the router's shell lists them); None for clients."""
        return None

    def zid(self) -> str:
        return member_zid(self.secret, self.run_id, self.role, self.ident)

    # -- hooks -------------------------------------------------------------------------------
    def on_startup(self) -> None:
        raise NotImplementedError

    def on_new_mail(self, mail: Mail) -> None:
        raise NotImplementedError

    def iterate(self) -> None:
        pass

    def on_idle(self, idle_s: float) -> None:
        """Called when no mail came for a while (``idle_s`` since the last)."""

    def on_exit(self) -> None:
        """Last words into the log (called once, before it is closed)."""

    def handle_signal_mail(self, mail: Mail) -> bool:
        if mail.tag == "signal":
            self.request_exit("signal", mail.key)
            return True
        return False

    def main_loop(self) -> None:
        last_mail = time.monotonic()
        while self.exit_kind is None:
            mail = self.mail.get(timeout=1.0)
            if mail is None:
                self.on_idle(time.monotonic() - last_mail)
                continue
            last_mail = time.monotonic()
            if not self.handle_signal_mail(mail):
                self.on_new_mail(mail)
            if self.exit_kind is None:
                self.iterate()
        self.settle()

    def settle(self) -> None:
        """Read the mail already queued (for up to :data:`SETTLE_S`) so that a higher-priority exit
        cause that arrived together with the first one wins."""
        deadline = time.monotonic() + SETTLE_S
        while True:
            mail = self.mail.get(timeout=max(0.0, deadline - time.monotonic()))
            if mail is None:
                return
            if mail.tag == "signal":
                self.request_exit("signal", mail.key)
            else:
                self.on_exit_mail(mail)

    def on_exit_mail(self, mail: Mail) -> None:
        """Mail read while settling (only exit causes matter then)."""

    # -- the process -------------------------------------------------------------------------
    def run(self) -> int:
        signals_to_mail(self.mail)
        try:
            conf = build_config(self.zenoh_params, role=self.zenoh_role, endpoint=self.endpoint,
                                run_id=self.run_id, zid=self.zid(), members=self.members())
            opener = open_session if self.zenoh_role == "client" else _open_router
            with opener(conf, retry_s=self.connect_s) as session:
                self.session = session
                try:
                    self.on_startup()
                    self.main_loop()
                finally:
                    for s in self.subs:
                        try:
                            s.undeclare()
                        except Exception:
                            pass
        except Exception as exc:   # report, flush, exit non-zero: never lose the log
            self.exit_kind = None
            self.request_exit("error", f"{type(exc).__name__}: {exc}")
        finally:
            try:
                self.on_exit()
            finally:
                self.log.close()
        self.report_exit()
        return self.exit_code

    def report_exit(self) -> None:
        print(f"{self.role} {self.ident}: {self.exit_reason}", file=sys.stderr)


def _open_router(conf, retry_s: float = 0.0):
    import zenoh
    return zenoh.open(conf)

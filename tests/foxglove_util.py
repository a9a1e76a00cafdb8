"""A test client of the Foxglove WebSocket protocol (subprotocol foxglove.sdk.v1): advertise ->
subscribe -> binary MessageData frames (opcode 1, u32 subscription id, u64 log time, payload),
protobuf payloads decoded with the schema the server advertised."""
from __future__ import annotations

import base64
import json
import threading


def message_class(schema_b64: str, name: str):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(schema_b64))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


class FoxgloveClient:
    """The Foxglove WebSocket protocol (subprotocol foxglove.sdk.v1): advertise -> subscribe ->
    binary MessageData frames (opcode 1, u32 subscription id, u64 log time, payload)."""

    def __init__(self, url: str, topic: str, *more: str) -> None:
        from websockets.sync.client import connect
        self.ws = connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=20)
        self.topic = topic
        self.topics = (topic, *more)
        self.cls = None
        self.decoders: dict[int, tuple[str, object]] = {}     # subscription id -> (topic, decode)
        self.messages: list[tuple[int, object]] = []          # the first topic's (log time, message)
        self.other: list[tuple[str, int, object]] = []        # (topic, log time, message) of the others
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            for frame in self.ws:
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get("op") == "advertise":
                        subs = []
                        for ch in msg["channels"]:
                            if ch["topic"] in self.topics and ch["topic"] not in {t for t, _ in
                                                                                  self.decoders.values()}:
                                if ch["encoding"] == "protobuf":
                                    dec = message_class(ch["schema"], ch["schemaName"]).FromString
                                else:
                                    assert ch["encoding"] == "json"
                                    dec = json.loads
                                sid = 1 + self.topics.index(ch["topic"])
                                self.decoders[sid] = (ch["topic"], dec)
                                subs.append({"id": sid, "channelId": ch["id"]})
                                if ch["topic"] == self.topic:
                                    self.cls = dec
                        if subs:
                            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif frame[0] == 1:
                    sub = int.from_bytes(frame[1:5], "little")
                    log_time = int.from_bytes(frame[5:13], "little")
                    if sub in self.decoders:
                        topic, dec = self.decoders[sub]
                        m = dec(frame[13:])   # type: ignore[operator]
                        if topic == self.topic:
                            self.messages.append((log_time, m))
                        else:
                            self.other.append((topic, log_time, m))
        except Exception:
            pass
        finally:
            self.done.set()

    def close(self) -> None:
        try:
            self.ws.close()
        except Exception:
            pass
        self.done.wait(10)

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

    def __init__(self, url: str, topic: str) -> None:
        from websockets.sync.client import connect
        self.ws = connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], open_timeout=20)
        self.topic = topic
        self.cls = None
        self.messages: list[tuple[int, object]] = []
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            for frame in self.ws:
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get("op") == "advertise" and self.cls is None:
                        for ch in msg["channels"]:
                            if ch["topic"] == self.topic:
                                assert ch["encoding"] == "protobuf"
                                self.cls = message_class(ch["schema"], ch["schemaName"])
                                self.ws.send(json.dumps({"op": "subscribe",
                                                         "subscriptions": [{"id": 1, "channelId": ch["id"]}]}))
                elif frame[0] == 1 and self.cls is not None:
                    sub = int.from_bytes(frame[1:5], "little")
                    log_time = int.from_bytes(frame[5:13], "little")
                    if sub == 1:
                        self.messages.append((log_time, self.cls.FromString(frame[13:])))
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

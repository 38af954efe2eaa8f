"""A small rosbridge v2 server: the JSON-over-websocket protocol of ``rosbridge_server``.

Enough of the protocol for the clients of the OM-Y rig (``roslibpy``, roslibjs): ``advertise``,
``unadvertise``, ``publish``, ``subscribe``, ``unsubscribe``; ``call_service`` is answered with a
failed ``service_response`` (no services here), ``set_level`` and ``auth`` are accepted. Topics are
routed like a ROS graph: a client's ``publish`` reaches the server-side handlers of that topic and
every other subscribed client; :meth:`RosbridgeServer.publish` reaches the subscribed clients.

Built on ``websockets`` (asyncio); it runs inside an event loop the caller owns (see
:mod:`upp.robot.sim_server`). For fault tests it can drop every connection without a closing
handshake (:meth:`RosbridgeServer.drop_clients`, as a pulled cable) and refuse new ones.
Every operation received is kept in :attr:`RosbridgeServer.received` (op, topic, message, time).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from http import HTTPStatus
from typing import Any

from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed

log = logging.getLogger(__name__)

Handler = Callable[[dict[str, Any]], None]
"""Called in the server's event loop with the ``msg`` of a message published on a topic."""

OPS = ("advertise", "unadvertise", "publish", "subscribe", "unsubscribe", "call_service", "set_level", "auth")


@dataclass
class Received:
    """One operation a client sent."""

    op: str
    topic: str | None
    msg: dict[str, Any] | None
    t_s: float  # time.monotonic() on arrival
    raw: dict[str, Any] = field(repr=False, default_factory=dict)


class RosbridgeServer:
    """The protocol side: connections, subscriptions, routing (module docstring)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 9090) -> None:
        self.host, self.port = host, int(port)
        self.received: list[Received] = []
        self.refuse = False
        self.connections_opened = 0
        self._lock = threading.Lock()
        self._subs: dict[str, set[ServerConnection]] = {}
        self._types: dict[str, str] = {}
        self._handlers: dict[str, list[Handler]] = {}
        self._clients: set[ServerConnection] = set()
        self._server: Server | None = None

    # ------------------------------------------------------------------------------ lifecycle
    async def start(self) -> None:
        """Listen (``port=0``: any free port; :attr:`port` is the one bound)."""
        self._server = await serve(
            self._serve, self.host, self.port, process_request=self._process_request, max_size=2**24
        )
        self.port = int(self._server.sockets[0].getsockname()[1])
        log.info("rosbridge server on ws://%s:%d", self.host, self.port)

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def _process_request(self, connection: ServerConnection, request: Any) -> Any:
        if self.refuse:
            return connection.respond(HTTPStatus.SERVICE_UNAVAILABLE, "refusing connections (fault test)\n")
        return None

    def drop_clients(self) -> int:
        """Cut every connection without a closing handshake (call in the loop); returns how many."""
        clients = list(self._clients)
        for ws in clients:
            ws.transport.abort()
        return len(clients)

    @property
    def client_count(self) -> int:
        return len(self._clients)

    # ------------------------------------------------------------------------------ topics
    def on_publish(self, topic: str, handler: Handler) -> None:
        """Call ``handler`` with every message a client publishes on ``topic``."""
        self._handlers.setdefault(topic, []).append(handler)

    def subscribers(self, topic: str) -> int:
        return len(self._subs.get(topic, ()))

    async def publish(self, topic: str, msg: dict[str, Any]) -> None:
        """Send ``msg`` to the clients subscribed to ``topic`` (a closed one is skipped)."""
        targets = list(self._subs.get(topic, ()))
        if not targets:
            return
        text = json.dumps({"op": "publish", "topic": topic, "msg": msg})
        await asyncio.gather(*(self._send(ws, text) for ws in targets))

    @staticmethod
    async def _send(ws: ServerConnection, text: str) -> None:
        with contextlib.suppress(ConnectionClosed):
            await ws.send(text)

    # ------------------------------------------------------------------------------ protocol
    async def _serve(self, ws: ServerConnection) -> None:
        self._clients.add(ws)
        self.connections_opened += 1
        try:
            async for text in ws:
                try:
                    message = json.loads(text)
                    op = message["op"]
                except (ValueError, KeyError, TypeError):
                    log.warning("rosbridge: not a rosbridge message: %.200s", text)
                    continue
                await self._handle(ws, op, message)
        except ConnectionClosed:
            pass
        finally:
            self._clients.discard(ws)
            for subs in self._subs.values():
                subs.discard(ws)

    async def _handle(self, ws: ServerConnection, op: str, message: dict[str, Any]) -> None:
        topic = message.get("topic")
        msg = message.get("msg") if op == "publish" else None
        with self._lock:
            self.received.append(Received(op, topic, msg, time.monotonic(), message))
        if op == "subscribe":
            if message.get("compression", "none") not in ("none", None):
                log.warning(
                    "rosbridge: compression %r not supported; sending plain JSON", message["compression"]
                )
            self._subs.setdefault(topic, set()).add(ws)
        elif op == "unsubscribe":
            self._subs.get(topic, set()).discard(ws)
        elif op == "advertise":
            self._types[topic] = str(message.get("type"))
        elif op == "publish":
            for handler in self._handlers.get(topic, ()):
                try:
                    handler(msg)
                except Exception:  # a bad message must not end the connection
                    log.exception("rosbridge: handler of %s failed on a message", topic)
            others = [c for c in self._subs.get(topic, ()) if c is not ws]
            text = json.dumps({"op": "publish", "topic": topic, "msg": msg})
            await asyncio.gather(*(self._send(c, text) for c in others))
        elif op == "call_service":
            reply = {
                "op": "service_response",
                "service": message.get("service"),
                "values": {},
                "result": False,
            }
            if "id" in message:
                reply["id"] = message["id"]
            await self._send(ws, json.dumps(reply))
        elif op not in OPS:
            log.warning("rosbridge: unsupported operation %r ignored", op)

    def received_on(self, topic: str, op: str = "publish") -> list[Received]:
        """The operations ``op`` received on ``topic``, in order."""
        with self._lock:
            return [r for r in self.received if r.topic == topic and r.op == op]

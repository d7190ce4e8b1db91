"""The live view: a Foxglove WebSocket server fed by the flight recorder.

``LiveView`` is a recorder sink (logs/recorder.py): the recorder hands it every message it
writes, already encoded, and the view serves them on the channels logs/topics.py
describes, the same topics, schemas and JSON as the MCAP file. Foxglove connects to
``ws://HOST:PORT`` (foxglove-sdk's server, WebSocket subprotocol ``foxglove.sdk.v1``).

The flight never waits for a viewer. ``write`` appends to a bounded queue (a deque:
constant time, no lock held by anyone else) and returns; when the queue is full the
oldest message is dropped and counted. A publisher thread drains the queue into the
SDK's channels every ``publish_period_s``; the SDK keeps a backlog per client
(``client_backlog``) and drops the oldest data for a client that does not read. With
``realtime`` (default) the publisher thread asks for SCHED_RR 4 (best effort), below the
link's threads (5) and the setpoint stream (10): preempted by CPU-bound processes while
holding Python's GIL, it would stall the stream behind it (gcs/link.py does the same for
its threads). A client
joining mid-flight first gets the latched messages (the static frames, the plan's path
and scene, the trail so far), sent again whenever a client subscribes to their channel.

``parse_address("[HOST:]PORT")`` reads the command line's ``--live`` value.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

from logs import topics as T

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765


class LiveAddressError(ValueError):
    """A bad --live value (exit 2)."""

    exit_code = 2


@dataclass(frozen=True)
class LiveAddress:
    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"


def parse_address(text: str) -> LiveAddress:
    """``PORT``, ``HOST:PORT`` or ``:PORT``; the host defaults to 127.0.0.1 (loopback)."""
    host, _, port_text = text.strip().rpartition(":")
    try:
        port = int(port_text)
    except ValueError:
        port = -1
    if not 0 <= port <= 65535 or (host and not host.replace(".", "").replace("-", "").isalnum()
                                  and host != "::"):
        raise LiveAddressError(f"--live {text!r}: expected [HOST:]PORT, e.g. 8765 or "
                               "0.0.0.0:8765")
    return LiveAddress(host or DEFAULT_HOST, port)


@dataclass(frozen=True)
class LiveStats:
    queued: int  # messages handed to the view
    published: int  # ... passed on to the server
    dropped: int  # ... dropped because the queue was full
    subscriptions: int  # subscribe requests seen


def _listener(view: LiveView) -> Any:
    """A foxglove ServerListener: a subscription asks for that channel's latched messages
    (the other callbacks keep the protocol's do-nothing defaults)."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            view._resend(str(channel.topic))

    return Listener()


class LiveView:
    """A Foxglove WebSocket server on ``address`` serving the recorder's channels."""

    def __init__(self, address: LiveAddress = LiveAddress(), *, queue_size: int = 20_000,
                 client_backlog: int = 2048, publish_period_s: float = 0.01,
                 name: str = "mintraj", realtime: bool = True) -> None:
        import foxglove  # only a live view needs the SDK

        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._queue: deque[tuple[T.Topic, int, bytes, str | None]] = deque(maxlen=queue_size)
        self._queued = self._published = self._dropped = self._subscriptions = 0
        self._channels: dict[str, Any] = {}
        self._latched: dict[str, dict[str, tuple[int, bytes]]] = {}
        self._resend_topics: set[str] = set()
        self._lock = threading.Lock()  # the publisher's state only; write() never takes it
        self._period_s = publish_period_s
        self._realtime = realtime
        try:
            self._server = foxglove.start_server(
                name=name, host=address.host, port=address.port, context=self._context,
                message_backlog_size=client_backlog, server_listener=_listener(self))
        except Exception as err:  # the SDK raises its own error for a port in use
            raise LiveAddressError(f"--live {address.host}:{address.port}: cannot serve there "
                                   f"({err})") from None
        self.address = LiveAddress(address.host, self._server.port)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="live-view", daemon=True)
        self._thread.start()

    # ---- the recorder's side: never blocks -------------------------------------------
    def write(self, topic: T.Topic, log_time_ns: int, data: bytes, latch: str | None) -> None:
        queue = self._queue
        if len(queue) == queue.maxlen:
            self._dropped += 1
        queue.append((topic, log_time_ns, data, latch))
        self._queued += 1

    # ---- the publisher thread --------------------------------------------------------
    def _channel(self, topic: T.Topic) -> Any:
        channel = self._channels.get(topic.name)
        if channel is None:
            schema = self._foxglove.Schema(name=topic.schema_name, encoding=T.SCHEMA_ENCODING,
                                           data=topic.schema_bytes)
            channel = self._channels[topic.name] = self._foxglove.Channel(
                topic.name, schema=schema, message_encoding=T.MESSAGE_ENCODING,
                context=self._context)
        return channel

    def _resend(self, topic_name: str) -> None:
        with self._lock:
            self._subscriptions += 1
            self._resend_topics.add(topic_name)

    def _publish_some(self) -> None:
        queue = self._queue
        while queue:
            topic, log_ns, data, latch = queue.popleft()
            with self._lock:
                if latch is not None:
                    self._latched.setdefault(topic.name, {})[latch] = (log_ns, data)
                self._channel(topic).log(data, log_time=log_ns)
                self._published += 1
        with self._lock:
            again, self._resend_topics = self._resend_topics, set()
            for name in again:
                channel = self._channels.get(name)
                if channel is None:
                    continue
                for log_ns, data in (self._latched.get(name) or {}).values():
                    channel.log(data, log_time=log_ns)

    def _run(self) -> None:
        if self._realtime:
            with contextlib.suppress(AttributeError, OSError):  # pid 0: this thread
                os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(4))
        while not self._stop.is_set():
            self._publish_some()
            time.sleep(self._period_s)
        self._publish_some()

    # ---- lifetime --------------------------------------------------------------------
    def stats(self) -> LiveStats:
        return LiveStats(self._queued, self._published, self._dropped, self._subscriptions)

    def close(self) -> None:
        """Publish what is queued, then stop the server. Safe to call twice."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=5)
        self._server.stop()

    def __enter__(self) -> LiveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

"""A minimal client of the Foxglove WebSocket protocol (subprotocol ``foxglove.sdk.v1``), for the bridge's test and
benchmark (tests/graph/test_graph_foxglove.py, benchmarks/graph.py --foxglove).

Connects (retrying until the server listens), reads ``serverInfo`` and the ``advertise`` messages, subscribes
with the protocol's own ``subscribe`` message and collects the binary frames: message data (opcode 1:
subscription id, log time [ns], payload) and server time (opcode 2). Runs on its own thread with its own
event loop, so a test or a benchmark can start it beside a graph run.
"""
from __future__ import annotations

import asyncio
import json
import struct
import threading
import time

SUBPROTOCOL = 'foxglove.sdk.v1'
MESSAGE_DATA, TIME = 0x01, 0x02


class FoxgloveClient(threading.Thread):
    """Connects to ``ws://host:port``, subscribes to ``topics`` (``None``: every advertised channel) as soon as they
    are advertised, and records until :meth:`close` or ``duration_s`` after connecting.

    Attributes
    ----------
    server_info : dict or None
        The ``serverInfo`` message.
    channels : dict
        ``{topic: channel}`` of every ``advertise``d channel (``id``, ``encoding``, ``schemaName``, ...).
    advertises : list of list of str
        The topics of each ``advertise`` message, in order.
    messages : dict
        ``{topic: [(log_time_ns, receive_monotonic_s, payload), ...]}`` of the subscribed channels.
    times : list of int
        The server times [ns] received.
    error : BaseException or None
        What ended the client abnormally.
    closed_by_server : bool
        The server closed the connection (the bridge stopped at the end of the run).
    """

    def __init__(self, port: int, topics=None, *, host: str = '127.0.0.1', connect_timeout_s: float = 60.0,
                 duration_s: float = 3600.0, keep_payload: bool = True):
        super().__init__(daemon=True)
        self.url = f'ws://{host}:{port}'
        self.wanted = None if topics is None else set(topics)
        self.connect_timeout_s, self.duration_s, self.keep_payload = connect_timeout_s, duration_s, keep_payload
        self.server_info = None
        self.channels: dict[str, dict] = {}
        self.messages: dict[str, list] = {}
        self.times: list[int] = []
        self.bytes = 0
        self.error = None
        self.closed_by_server = False
        self.advertises: list[list[str]] = []
        self.connected = threading.Event()
        self.subscribed = threading.Event()
        self._halt = threading.Event()

    def close(self, timeout_s: float = 10.0) -> None:
        self._halt.set()
        self.join(timeout_s)

    def run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as exc:  # noqa: BLE001 - reported to the caller
            self.error = exc

    async def _connect(self):
        import websockets
        deadline = time.monotonic() + self.connect_timeout_s
        while True:
            try:
                return await websockets.connect(self.url, subprotocols=[SUBPROTOCOL], max_size=None)
            except OSError:
                if time.monotonic() > deadline or self._halt.is_set():
                    raise
                await asyncio.sleep(0.1)

    async def _main(self) -> None:
        import websockets
        ws = await self._connect()
        self.connected.set()
        subs: dict[int, str] = {}
        end = time.monotonic() + self.duration_s
        try:
            while not self._halt.is_set() and time.monotonic() < end:
                try:
                    m = await asyncio.wait_for(ws.recv(), 0.2)
                except asyncio.TimeoutError:
                    continue
                except websockets.ConnectionClosed:   # the bridge stopped: the run is over
                    self.closed_by_server = True
                    return
                if isinstance(m, str):
                    msg = json.loads(m)
                    if msg.get('op') == 'serverInfo':
                        self.server_info = msg
                    elif msg.get('op') == 'advertise':
                        self.advertises.append([ch['topic'] for ch in msg['channels']])
                        new = []
                        for ch in msg['channels']:
                            self.channels[ch['topic']] = ch
                            if self.wanted is None or ch['topic'] in self.wanted:
                                sid = len(subs) + 1
                                subs[sid] = ch['topic']
                                self.messages.setdefault(ch['topic'], [])
                                new.append({'id': sid, 'channelId': ch['id']})
                        if new:
                            await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': new}))
                        if self.wanted is not None and self.wanted <= set(subs.values()):
                            self.subscribed.set()
                    continue
                self.bytes += len(m)
                if m[0] == MESSAGE_DATA:
                    sid, t = struct.unpack_from('<IQ', m, 1)
                    topic = subs.get(sid)
                    if topic is not None:
                        self.messages[topic].append((t, time.monotonic(), bytes(m[13:]) if self.keep_payload else None))
                elif m[0] == TIME:
                    self.times.append(struct.unpack_from('<Q', m, 1)[0])
        finally:
            await ws.close()

"""A DEALER connection to an atcsim server with request ids, timeouts and pipelining."""

from __future__ import annotations

import itertools
import time
from typing import Dict

import zmq

from atcsim._proto import pb
from atcsim.errors import AtcsimError, AtcsimTimeout

PROTOCOL_VERSION = 1
# Below this, pyzmq's zero-copy send costs more than the copy it saves (its tracking machinery:
# 45 vs 19 us for a 10 KB step request here), so small requests are copied.
_ZERO_COPY_BYTES = 1 << 16
_BODIES = ("hello", "make", "reset", "step", "close", "stats")


class Connection:
    """One socket to one server. Several requests may be in flight: ``send`` returns a request
    id and ``recv`` waits for that id's response, keeping others that arrive first."""

    def __init__(self, endpoint: str, timeout_s: float = 60.0, context: zmq.Context | None = None,
                 spin_us: float = 0.0):
        """``spin_us``: busy-poll this long for a reply before sleeping in the kernel. A woken
        process pays a scheduler hop and cold caches (about 60 us per round trip on a 2-core VM,
        bench/client_bench.py); spinning trades a core's time for that latency."""
        self.endpoint = endpoint
        self.timeout_s = timeout_s
        self.spin_ns = int(spin_us * 1000)
        self._context = context or zmq.Context.instance()
        self._socket = self._context.socket(zmq.DEALER)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.connect(endpoint)
        self._rcvtimeo = -1
        self._ids = itertools.count(1)
        self._pending: Dict[int, pb.Response] = {}
        self._frames: Dict[int, list] = {}  # out-of-band tensor frames of pending responses
        self._outstanding: set[int] = set()

    def send(self, kind: str, message) -> int:
        """Sends a request whose body is ``message`` (a ``pb.<Kind>Request``); returns its id."""
        if kind not in _BODIES:
            raise ValueError(f"unknown request kind {kind!r}; one of {_BODIES}")
        request = pb.Request()
        getattr(request, kind).CopyFrom(message)
        return self.send_request(request)

    def send_request(self, request: "pb.Request") -> int:
        """Sends a ``pb.Request`` whose body the caller filled in place, stamping the protocol
        version and a fresh id; returns the id. Saves ``send``'s copy of the body (the hot step
        path); the message should be fresh each time, since upb frees old field values only with
        the message."""
        request.protocol_version = PROTOCOL_VERSION
        request.request_id = request_id = next(self._ids)
        payload = request.SerializeToString()
        self._socket.send(payload, copy=len(payload) < _ZERO_COPY_BYTES)
        self._outstanding.add(request_id)
        return request_id

    def send_raw(self, payload: bytes) -> None:
        """Sends raw bytes (for protocol tests)."""
        self._socket.send(payload)

    def recv_raw(self, timeout_s: float | None = None) -> pb.Response:
        """Receives the next response, whatever its id."""
        timeout = self.timeout_s if timeout_s is None else timeout_s
        # A receive timeout on the socket rather than zmq_poll: one wake-up less per round trip.
        timeout_ms = max(1, int(timeout * 1000))
        if timeout_ms != self._rcvtimeo:
            self._socket.setsockopt(zmq.RCVTIMEO, timeout_ms)
            self._rcvtimeo = timeout_ms
        frame = None
        if self.spin_ns:
            deadline = time.perf_counter_ns() + self.spin_ns
            while frame is None and time.perf_counter_ns() < deadline:
                try:
                    frame = self._socket.recv(zmq.NOBLOCK, copy=False)
                except zmq.Again:
                    pass
        try:
            if frame is None:
                frame = self._socket.recv(copy=False)
        except zmq.Again:
            raise AtcsimTimeout(f"no response from {self.endpoint} within {timeout} s") from None
        response = pb.Response()
        response.ParseFromString(frame.buffer)
        if frame.more:
            # Tensor frames of a tensor_frames pool's batch; the Tensors say which is which.
            extra = []
            while True:
                part = self._socket.recv(copy=False)
                extra.append(part)
                if not part.more:
                    break
            self._frames[response.request_id] = extra
        return response

    def recv(self, request_id: int, timeout_s: float | None = None):
        """Waits for the response to ``request_id``; returns its body or raises AtcsimError."""
        return self.recv_with_frames(request_id, timeout_s)[0]

    def recv_with_frames(self, request_id: int, timeout_s: float | None = None):
        """Like ``recv``, but returns ``(body, frames)``: the ``zmq.Frame``s after the response
        frame, which Tensors with ``frame = k`` hold as ``frames[k - 1]`` (empty for most)."""
        if request_id not in self._outstanding:
            raise ValueError(f"request {request_id} is not in flight")
        while request_id not in self._pending:
            response = self.recv_raw(timeout_s)
            self._pending[response.request_id] = response
        response = self._pending.pop(request_id)
        frames = self._frames.pop(request_id, ())
        self._outstanding.discard(request_id)
        if response.status.code != pb.OK:
            raise AtcsimError(pb.StatusCode.Name(response.status.code), response.status.message)
        body = response.WhichOneof("body")
        return (getattr(response, body) if body else None), frames

    def call(self, kind: str, message):
        """Sends a request and waits for its response body."""
        return self.recv(self.send(kind, message))

    def close(self) -> None:
        """Closes the socket."""
        if not self._socket.closed:
            self._socket.close(linger=0)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

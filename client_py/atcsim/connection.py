"""A DEALER connection to an atcsim server with request ids, timeouts and pipelining.

A request is a ``pb.Request`` frame, followed for a step by a frame with its actions; a response
is a ``pb.Response`` frame, followed for an OK batch or policy by a frame with its arrays
(proto/atcsim/v2/atcsim.proto)."""

from __future__ import annotations

import itertools
from typing import Dict

import zmq

from atcsim._proto import pb
from atcsim.curve import CurveKeys
from atcsim.errors import AtcsimError, AtcsimTimeout

PROTOCOL_VERSION = 2
# Below this, pyzmq's zero-copy send costs more than the copy it saves (its tracking machinery),
# so small frames are copied.
_ZERO_COPY_BYTES = 1 << 16
_BODIES = ("hello", "make", "reset", "step", "close", "stats", "policy", "get_state",
           "set_state")


class Connection:
    """One socket to one server. Several requests may be in flight: ``send`` returns a request
    id and ``recv`` waits for that id's response, keeping others that arrive first. ``curve``:
    the keys for a server that requires CURVE (atcsim.curve); None takes them from the
    ATCSIM_CURVE_* environment variables where set, for a tcp:// endpoint (a local socket is
    a private server's), and False uses none."""

    def __init__(self, endpoint: str, timeout_s: float = 60.0, context: zmq.Context | None = None,
                 curve: CurveKeys | None | bool = None):
        self.endpoint = endpoint
        self._timeout_s = timeout_s
        if curve is None:
            curve = CurveKeys.from_env() if endpoint.startswith("tcp://") else None
        self._curve = curve or None
        self._context = context or zmq.Context.instance()
        self._socket = self._context.socket(zmq.DEALER)
        self._socket.setsockopt(zmq.LINGER, 0)
        if self._curve is not None:
            self._curve.apply(self._socket)
        self._socket.connect(endpoint)
        self._default_rcvtimeo = max(1, int(timeout_s * 1000))
        self._socket.setsockopt(zmq.RCVTIMEO, self._default_rcvtimeo)
        self._rcvtimeo = self._default_rcvtimeo
        self._ids = itertools.count(1)
        # Responses (with their second frames) that arrived while another request was awaited.
        self._pending: Dict[int, tuple] = {}
        self._outstanding: set[int] = set()

    @property
    def timeout_s(self) -> float:
        """How long a receive waits for a response unless the call says otherwise."""
        return self._timeout_s

    @timeout_s.setter
    def timeout_s(self, value: float) -> None:
        self._timeout_s = value
        self._default_rcvtimeo = max(1, int(value * 1000))

    def send(self, kind: str, message, reply_slot: int | None = None, payload=None) -> int:
        """Sends a request whose body is ``message`` (a ``pb.<Kind>Request``), with the reply
        slot of a shared-memory pool and the second frame (a step's actions, as bytes or a
        buffer) if given; returns its id."""
        if kind not in _BODIES:
            raise ValueError(f"unknown request kind {kind!r}; one of {_BODIES}")
        request = pb.Request()
        getattr(request, kind).CopyFrom(message)
        if reply_slot is not None:
            request.reply_slot = reply_slot
        return self.send_request(request, payload)

    def send_request(self, request: "pb.Request", payload=None) -> int:
        """Sends a ``pb.Request`` whose body the caller filled, stamping the protocol version
        and a fresh id, with ``payload`` as its second frame if given; returns the id. A caller
        may keep one request and send it again: only the id changes."""
        request.protocol_version = PROTOCOL_VERSION
        request.request_id = request_id = next(self._ids)
        header = request.SerializeToString()
        if payload is None:
            self._socket.send(header)
        else:
            self._socket.send(header, zmq.SNDMORE)
            self._socket.send(payload, copy=len(payload) < _ZERO_COPY_BYTES)
        self._outstanding.add(request_id)
        return request_id

    def send_raw(self, *frames: bytes) -> None:
        """Sends raw frames as one message (for protocol tests)."""
        self._socket.send_multipart(list(frames))

    def recv_raw(self, timeout_s: float | None = None) -> pb.Response:
        """Receives the next response, whatever its id (for protocol tests; a second frame is
        dropped)."""
        return self._receive(timeout_s)[0]

    def _receive(self, timeout_s: float | None):
        """The next response and its second frame (a ``zmq.Frame``, or None)."""
        socket = self._socket
        if timeout_s is not None or self._rcvtimeo != self._default_rcvtimeo:
            # A receive timeout on the socket rather than zmq_poll: one wake-up less per round
            # trip. Set only when it changes.
            timeout_ms = max(1, int((self.timeout_s if timeout_s is None else timeout_s) * 1000))
            if timeout_ms != self._rcvtimeo:
                socket.setsockopt(zmq.RCVTIMEO, timeout_ms)
                self._rcvtimeo = timeout_ms
        try:
            frame = socket.recv(copy=False)
        except zmq.Again:
            timeout = self.timeout_s if timeout_s is None else timeout_s
            why = ""
            if self._curve is not None:
                why = ("; with CURVE keys this is also what a failed handshake looks like: check "
                       "the server's public key, and that this client's public key is in the "
                       "server's --authorized-clients")
            raise AtcsimTimeout(f"no response from {self.endpoint} within {timeout} s{why}") \
                from None
        response = pb.Response()
        # From bytes, not frame.buffer: upb parses a memoryview slower than a copy of a frame
        # this small.
        response.ParseFromString(frame.bytes)
        blob = None
        if frame.more:  # a message arrives whole, so its second frame is already here
            blob = socket.recv(copy=False)
            while blob.more:  # frames the protocol does not have: drained unread
                blob = socket.recv(copy=False)
        return response, blob

    def recv(self, request_id: int, timeout_s: float | None = None):
        """Waits for the response to ``request_id``; returns its body or raises AtcsimError."""
        return self.recv_with_blob(request_id, timeout_s)[0]

    def recv_with_blob(self, request_id: int, timeout_s: float | None = None):
        """Like ``recv``, but returns ``(body, blob)``: the response's second frame as a
        ``zmq.Frame`` (a batch's arrays, a policy's actions), or None."""
        arrived = self._pending.pop(request_id, None)
        if arrived is None:
            if request_id not in self._outstanding:
                raise ValueError(f"request {request_id} is not in flight")
            while True:
                arrived = self._receive(timeout_s)
                if arrived[0].request_id == request_id:
                    break
                self._pending[arrived[0].request_id] = arrived  # another request's; kept
        response, blob = arrived
        self._outstanding.discard(request_id)
        if response.status.code:  # OK is 0
            raise AtcsimError(pb.StatusCode.Name(response.status.code), response.status.message,
                              response.status.field)
        body = response.WhichOneof("body")
        return (getattr(response, body) if body else None), blob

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

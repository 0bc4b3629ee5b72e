"""A DEALER connection to an atcsim server with request ids, timeouts and pipelining."""

from __future__ import annotations

import itertools
from typing import Dict

import numpy as np
import zmq

from atcsim._proto import pb
from atcsim.errors import AtcsimError, AtcsimTimeout

try:
    from atcsim._wire import splice as _splice
except ImportError:  # not compiled: round_trip_packed, its one user, is then never called
    _splice = None

PROTOCOL_VERSION = 1
# Below this, pyzmq's zero-copy send costs more than the copy it saves (its tracking machinery:
# 45 vs 19 us for a 10 KB step request here), so small requests are copied.
_ZERO_COPY_BYTES = 1 << 16
_BODIES = ("hello", "make", "reset", "step", "close", "stats", "policy")
_REPLY_SLOT_TAG = b"\x18"  # Request.reply_slot: field 3, varint


def varint(value: int) -> bytes:
    """Protobuf's base-128 varint of a non-negative int."""
    if value < 0x80:
        return bytes((value,))
    out = bytearray()
    while value >= 0x80:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


class StepEncoder:
    """Serialises the step requests of one pool for one set of env ids (None: the whole pool)
    by splicing: the bytes protobuf writes for a ``Request`` are its protocol version, its id,
    then the step body, whose last field is the actions blob; only the id and the blob change
    from step to step, so the rest (pool id, env ids, shape) is serialised once, here, by
    protobuf itself. Saves building and serialising a message per step (1.6 us in a tight loop,
    several times that in a round trip, where the client's code runs with cold caches; for a
    half-pool step naming 64 env ids, 47 us against 12 us in a tight loop). A test checks the
    bytes against ``SerializeToString``. Ids that protobuf refuses raise here, as on the message
    path."""

    def __init__(self, pool_id: int, shape: tuple, env_ids=None):
        self.shape = tuple(shape)
        size = 4 * int(np.prod(self.shape))
        templates = []
        for fill in (b"\x00", b"\xff"):
            request = pb.Request(protocol_version=PROTOCOL_VERSION)
            request.step.pool_id = pool_id
            if env_ids is not None:
                request.step.env_ids.extend([int(i) for i in env_ids])
            request.step.actions.dtype = pb.FLOAT32
            request.step.actions.shape.extend(self.shape)
            request.step.actions.data = fill * size
            templates.append(request.SerializeToString())
        version = pb.Request(protocol_version=PROTOCOL_VERSION).SerializeToString()
        head, tail = (t[:len(t) - size] for t in templates)
        # The splice is sound only if the blob comes last and the version first; a runtime that
        # orders fields otherwise gets the message path (``usable`` False).
        self.usable = (head == tail and templates[0].startswith(version) and
                       templates[1].endswith(b"\xff" * size))
        self._version = version + b"\x10"  # field 2 (request_id), varint
        self._body = head[len(version):]

    def encode(self, request_id: int, data: bytes, reply_slot: int | None = None) -> bytes:
        """The serialised request with this id and actions blob, and the reply slot (field 3,
        between the id and the body) of a shared-memory pool if one is named."""
        slot = b"" if reply_slot is None else _REPLY_SLOT_TAG + varint(reply_slot)
        return b"".join((self._version, varint(request_id), slot, self._body, data))


class Connection:
    """One socket to one server. Several requests may be in flight: ``send`` returns a request
    id and ``recv`` waits for that id's response, keeping others that arrive first."""

    def __init__(self, endpoint: str, timeout_s: float = 60.0, context: zmq.Context | None = None):
        self.endpoint = endpoint
        self._timeout_s = timeout_s
        self._context = context or zmq.Context.instance()
        self._socket = self._context.socket(zmq.DEALER)
        self._socket.setsockopt(zmq.LINGER, 0)
        self._socket.connect(endpoint)
        self._default_rcvtimeo = max(1, int(timeout_s * 1000))
        self._socket.setsockopt(zmq.RCVTIMEO, self._default_rcvtimeo)
        self._rcvtimeo = self._default_rcvtimeo
        self._ids = itertools.count(1)
        # Responses (with their frames) that arrived while another request was awaited.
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

    def send(self, kind: str, message, reply_slot: int | None = None) -> int:
        """Sends a request whose body is ``message`` (a ``pb.<Kind>Request``), with the reply
        slot of a shared-memory pool if given; returns its id."""
        if kind not in _BODIES:
            raise ValueError(f"unknown request kind {kind!r}; one of {_BODIES}")
        request = pb.Request()
        getattr(request, kind).CopyFrom(message)
        if reply_slot is not None:
            request.reply_slot = reply_slot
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

    def send_encoded(self, encoder: "StepEncoder", data: bytes,
                     reply_slot: int | None = None) -> int:
        """Sends the request ``encoder`` makes of ``data`` (and the reply slot) under a fresh
        id; returns the id. The step hot path: no message objects at all."""
        request_id = next(self._ids)
        payload = encoder.encode(request_id, data, reply_slot)
        self._socket.send(payload, copy=len(payload) < _ZERO_COPY_BYTES)
        self._outstanding.add(request_id)
        return request_id

    def send_raw(self, payload: bytes) -> None:
        """Sends raw bytes (for protocol tests)."""
        self._socket.send(payload)

    def recv_raw(self, timeout_s: float | None = None) -> pb.Response:
        """Receives the next response, whatever its id (for protocol tests; tensor frames that
        follow it are dropped)."""
        return self._receive(timeout_s)[0]

    def _receive(self, timeout_s: float | None):
        """The next response and the frames after it (a list, or () for a single frame)."""
        return self._read(self._receive_frame(timeout_s))

    def _receive_frame(self, timeout_s: float | None):
        """The next response's first frame, as a ``zmq.Frame``."""
        socket = self._socket
        if timeout_s is not None or self._rcvtimeo != self._default_rcvtimeo:
            # A receive timeout on the socket rather than zmq_poll: one wake-up less per round
            # trip. Set only when it changes (the hot path skips all of this).
            timeout_ms = max(1, int((self.timeout_s if timeout_s is None else timeout_s) * 1000))
            if timeout_ms != self._rcvtimeo:
                socket.setsockopt(zmq.RCVTIMEO, timeout_ms)
                self._rcvtimeo = timeout_ms
        try:
            return socket.recv(copy=False)
        except zmq.Again:
            timeout = self.timeout_s if timeout_s is None else timeout_s
            raise AtcsimTimeout(f"no response from {self.endpoint} within {timeout} s") from None

    def _read(self, frame):
        """The response in ``frame`` and the frames after it."""
        response = pb.Response()
        # From bytes, not frame.buffer: upb parses a memoryview 1-3 us slower than a copy of the
        # frame (a 3 KB single-env reply, or the small head of a packed batch).
        response.ParseFromString(frame.bytes)
        frames = ()
        if frame.more:
            # Tensor frames of a batch (tensor_frames and packed_tensors pools); the message
            # arrives whole, so its other parts are already here.
            frames = [self._socket.recv(copy=False)]
            while frames[-1].more:
                frames.append(self._socket.recv(copy=False))
        return response, frames

    def recv(self, request_id: int, timeout_s: float | None = None):
        """Waits for the response to ``request_id``; returns its body or raises AtcsimError."""
        return self.recv_with_frames(request_id, timeout_s)[0]

    def recv_with_frames(self, request_id: int, timeout_s: float | None = None):
        """Like ``recv``, but returns ``(body, frames)``: the ``zmq.Frame``s after the response
        frame, which Tensors with ``frame = k`` hold as ``frames[k - 1]`` (empty for most)."""
        arrived = self._pending.pop(request_id, None)
        if arrived is None:
            if request_id not in self._outstanding:
                raise ValueError(f"request {request_id} is not in flight")
            while True:
                arrived = self._receive(timeout_s)
                if arrived[0].request_id == request_id:
                    break
                self._pending[arrived[0].request_id] = arrived  # another request's; kept
        response, frames = arrived
        self._outstanding.discard(request_id)
        if response.status.code:  # OK is 0
            raise AtcsimError(pb.StatusCode.Name(response.status.code), response.status.message,
                              response.status.field)
        body = response.WhichOneof("body")
        return (getattr(response, body) if body else None), frames

    def recv_packed(self, request_id: int, decoder, timeout_s: float | None = None):
        """What ``decoder`` (an ``atcsim._wire.PackedReply``) makes of ``request_id``'s reply (the
        arrays, then the episode metrics) where it takes it whole, else None: the reply is then
        kept for ``recv_with_frames``, which reads it with protobuf. What the decoder declines
        (another request's reply, an error, a reply in frames) is never lost, only slower."""
        if request_id in self._pending or request_id not in self._outstanding:
            return None
        frame = self._receive_frame(timeout_s)
        if not frame.more:
            arrays = decoder(frame, request_id)
            if arrays is not None:
                self._outstanding.discard(request_id)
                return arrays
        arrived = self._read(frame)
        self._pending[arrived[0].request_id] = arrived
        return None

    def round_trip_packed(self, encoder: "StepEncoder", actions, decoder):
        """Sends the request ``encoder`` makes of ``actions`` and waits for its reply as
        ``recv_packed`` does; returns ``(request_id, what the decoder made of the reply or
        None)``, or None, sending nothing, where ``actions`` is not a float32, C-contiguous
        ndarray of the encoder's shape (checked in C). A single env's step in one call, needing
        atcsim._wire: each Python call or attribute on the way costs a round trip about a
        microsecond, since the thread runs with cold caches after the wait
        (bench/round_trip_split.py). So the receive after the send is ``recv_packed``'s written
        out rather than called; a change to one is owed to the other."""
        request_id = next(self._ids)
        payload = _splice(encoder._version, request_id, encoder._body, actions, encoder.shape)
        if payload is None:
            return None
        socket = self._socket
        socket.send(payload, copy=len(payload) < _ZERO_COPY_BYTES)
        self._outstanding.add(request_id)
        if self._rcvtimeo != self._default_rcvtimeo:
            return request_id, self.recv_packed(request_id, decoder)
        try:
            frame = socket.recv(copy=False)
        except zmq.Again:  # still in flight, as after recv's timeout
            raise AtcsimTimeout(f"no response from {self.endpoint} within {self.timeout_s} s"
                                ) from None
        if not frame.more:
            arrays = decoder(frame, request_id)
            if arrays is not None:
                self._outstanding.discard(request_id)
                return request_id, arrays
        arrived = self._read(frame)
        self._pending[arrived[0].request_id] = arrived
        return request_id, None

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

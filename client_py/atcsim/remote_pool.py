"""A pool of envs on a server: make, reset, step (blocking or pipelined), close."""

from __future__ import annotations

import mmap
import os
import weakref
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from atcsim._proto import pb
from atcsim.connection import Connection, StepEncoder
from atcsim.errors import AtcsimError, AtcsimTimeout
from atcsim.spec import ConfigLike, EnvSpec, config_to_proto

try:
    from atcsim import _wire
except ImportError:  # not compiled (client_py/setup.py): protobuf decodes every reply
    _wire = None

# Whether pools made from now on decode their packed replies with atcsim._wire where it takes
# them (see Connection.recv_packed); False: with protobuf alone. Both give the same arrays.
COMPILED_DECODE = _wire is not None

_LAYOUTS = ("packed", "frames", "inline")
_DTYPES = {pb.FLOAT32: np.float32, pb.UINT8: np.uint8, pb.INT32: np.int32, pb.FLOAT64: np.float64}
_F32 = np.dtype("<f4")
_BOOL = np.dtype(np.bool_)
# Step encoders kept for env id subsets; past this many the cache starts over.
_MAX_SUBSET_ENCODERS = 64
# Reply slots a pool asks for when shared memory is on: a request in flight holds one, and so do
# the arrays of its reply while any lives; a request sent while all are held gets its reply on
# the socket.
DEFAULT_SHARED_MEMORY_SLOTS = 4
_LOCAL_HOSTS = ("127.", "localhost", "[::1]")
# Batches whose packed blob is smaller than this take the socket even in a shared-memory pool:
# inside the reply message (Batch.packed) they cost less than a slot's bookkeeping
# (docs/benchmarks.md, "Python client over loopback"). The server uses the same line between
# message and frame.
SHARED_MEMORY_MIN_BYTES = 32 << 10
# A packed blob this large or larger travels in a frame after the message (codec.h,
# kTensorFrameMinBytes), which atcsim._wire leaves to protobuf.
TENSOR_FRAME_MIN_BYTES = 32 << 10


class _SlotHolder(np.ndarray):
    """The bytes of one reply slot as the base of every array viewing them. numpy makes a
    view's base the first array up the chain that owns its data or is of another type, so with
    a type of their own these bytes stay the views' base, and their finalizer runs only when
    the last view is gone."""


def endpoint_is_local(endpoint: str) -> bool:
    """Whether a server at ``endpoint`` runs on this machine, where its shared memory can be
    mapped: an ipc:// or inproc:// endpoint, or tcp:// on a loopback address."""
    if endpoint.startswith(("ipc://", "inproc://")):
        return True
    host = endpoint[len("tcp://"):] if endpoint.startswith("tcp://") else ""
    return host.startswith(_LOCAL_HOSTS)


class SharedSlots:
    """A pool's reply slots (MakeResponse.shared_memory), mapped read-only, and which of them
    are free: a request that names a slot holds it until its reply is read, and the reply's
    arrays until the last of them is gone."""

    def __init__(self, wire: "pb.SharedMemory"):
        """Maps the object; raises OSError when this process cannot (another machine, another
        user, a name already gone)."""
        import _posixshmem  # CPython's shm_open, without multiprocessing's resource tracker

        self.name, self.slots, self.slot_bytes = wire.name, wire.slots, wire.slot_bytes
        size = self.slots * self.slot_bytes
        fd = _posixshmem.shm_open(self.name, os.O_RDONLY, mode=0)
        try:
            if os.fstat(fd).st_size < size:
                raise OSError(f"shared memory {self.name} holds {os.fstat(fd).st_size} bytes, "
                              f"not the {size} its {self.slots} slots need")
            self._map = mmap.mmap(fd, size, mmap.MAP_SHARED, mmap.PROT_READ)
        finally:
            os.close(fd)
        self._free = list(range(self.slots - 1, -1, -1))  # take() hands out slot 0 first
        self._held: set = set()  # slots whose blob arrays still view
        self.viewed = 0  # how many blobs were viewed in their slot

    def take(self) -> Optional[int]:
        """A free slot for a request to name, or None when every slot is in flight."""
        return self._free.pop() if self._free else None

    def give_back(self, slot: int) -> None:
        """Frees a slot whose reply has been read (or whose request failed), unless arrays
        still view it; a slot already free stays free once."""
        if slot not in self._held and slot not in self._free:
            self._free.append(slot)

    def _release(self, slot: int) -> None:
        self._held.discard(slot)
        self.give_back(slot)

    def record(self, slot: int, dtype: np.dtype) -> np.ndarray:
        """The blob at the start of a slot as one record of ``dtype``, viewed in place,
        read-only; it holds the slot while any array views it (give_back leaves it alone until
        then): the client names it in no request meanwhile, so the server never overwrites it."""
        if dtype.itemsize > self.slot_bytes:
            raise AtcsimError("PROTOCOL", f"a blob of {dtype.itemsize} bytes does not fit a "
                              f"slot of {self.slot_bytes}")
        start = slot * self.slot_bytes
        holder = np.frombuffer(self._map, np.uint8, dtype.itemsize, start).view(_SlotHolder)
        self._held.add(slot)
        weakref.finalize(holder, self._release, slot)
        self.viewed += 1
        return holder.view(dtype).reshape(())

    def read(self, slot: int) -> bytes:
        """A copy of a whole slot (for decoders that read the Tensors' offsets)."""
        return self._map[slot * self.slot_bytes:(slot + 1) * self.slot_bytes]

    def close(self) -> None:
        """Unmaps the slots (left to the garbage collector while an array still views them)."""
        try:
            self._map.close()
        except BufferError:
            pass


def tensor_bytes(t: "pb.Tensor", frames: Sequence = (), packed: bytes = b""):
    """A tensor's bytes: inline, in the batch's packed blob, or in the out-of-band frame it
    names (tensor_frames and packed_tensors pools); read-only whatever the layout."""
    if not t.frame and not packed:
        return t.data
    size = int(np.prod(t.shape, dtype=np.int64)) * np.dtype(_DTYPES[t.dtype]).itemsize
    blob = frames[t.frame - 1].buffer.toreadonly() if t.frame else memoryview(packed)
    return blob[t.offset:t.offset + size]


def tensor_to_numpy(t: "pb.Tensor", frames: Sequence = (), packed: bytes = b"") -> np.ndarray:
    """Decodes a tensor without copying (the array is read-only and views the message bytes, or
    the ZeroMQ frame's, which it keeps alive)."""
    return np.frombuffer(tensor_bytes(t, frames, packed),
                         dtype=_DTYPES[t.dtype]).reshape(tuple(t.shape))


class PackedLayout:
    """Where each tensor of a packed batch of ``num_envs`` envs lies in its blob: the order and
    16-byte alignment MakeRequest.packed_tensors fixes, with the spec's shapes. ``dtype`` is
    the whole blob as one numpy record whose fields are the tensors: one array over the blob
    and a field lookup per tensor is the cheapest way numpy has to make the views."""

    ALIGNMENT = 16
    NAMES = ("obs", "reward", "terminated", "truncated", "active", "present", "autoreset",
             "state")

    def __init__(self, spec: EnvSpec, num_envs: int, with_state: bool):
        shape = (num_envs, spec.num_agents)
        fields = [(_F32, shape + (spec.obs_dim,)), (_F32, shape)] + [(_BOOL, shape)] * 4
        fields.append((_BOOL, (num_envs,)))
        if with_state:
            fields.append((np.dtype("<f8"), shape + (4,)))
        self.with_state = with_state
        offsets, end = [], 0
        for dtype, field_shape in fields:
            end = -(-end // self.ALIGNMENT) * self.ALIGNMENT
            offsets.append(end)
            end += dtype.itemsize * int(np.prod(field_shape, dtype=np.int64))
        self.offsets = offsets
        self.size = end  # the blob's length
        # (offset, dtype, shape) of each tensor, for atcsim._wire.PackedReply.
        self.fields = [(offset, dtype, shape) for offset, (dtype, shape) in zip(offsets, fields)]
        self.dtype = np.dtype({"names": list(self.NAMES[:len(fields)]), "formats": fields,
                               "offsets": offsets, "itemsize": end})


def metrics_to_dict(m: "pb.EpisodeMetrics") -> Dict[str, Any]:
    """One finished episode's metrics as a plain dict."""
    return {
        "env_id": m.env_id, "seed": m.seed, "num_aircraft": m.num_aircraft,
        "intrusions": m.intrusions, "actions": m.actions,
        "actions_per_aircraft": list(m.actions_per_aircraft),
        "distance_overhead": m.distance_overhead, "steps": m.steps,
        "aircraft_exited": m.aircraft_exited, "episode_return": m.episode_return,
        "terminated": m.terminated, "truncated": m.truncated,
        "closed_by_autoreset": m.closed_by_autoreset,
    }


@dataclass(slots=True)
class Batch:
    """Decoded results for B envs, in request order."""
    env_ids: np.ndarray       # [B]
    obs: np.ndarray           # [B, A, obs_dim] float32
    reward: np.ndarray        # [B, A] float32
    terminated: np.ndarray    # [B, A] bool
    truncated: np.ndarray     # [B, A] bool
    active: np.ndarray        # [B, A] bool: the slot holds a transition
    present: np.ndarray       # [B, A] bool: the aircraft is still flying after the call
    autoreset: np.ndarray     # [B] bool
    episodes: List[Dict[str, Any]]
    state: Optional[np.ndarray]  # [B, A, 4] (x, y, heading, present) when made with_state

    @staticmethod
    def decode(b: "pb.Batch", spec: EnvSpec, env_ids: Optional[np.ndarray] = None,
               frames: Sequence = ()) -> "Batch":
        """Decodes a batch whose env ids the caller already knows (those it asked for, in order)
        with the shapes the spec fixes: no per-tensor dtype and shape lookups, the cost that
        dominates small batches. ``from_proto`` is the general, self-describing decoder; a test
        checks that the two agree."""
        if env_ids is None:
            env_ids = np.array(b.env_ids, dtype=np.int64)
        shape = (len(env_ids), spec.num_agents)
        blob = (lambda t: t.data) if not frames else (lambda t: tensor_bytes(t, frames))
        return Batch(
            env_ids=env_ids,
            obs=np.frombuffer(blob(b.obs), _F32).reshape(shape + (spec.obs_dim,)),
            reward=np.frombuffer(blob(b.reward), _F32).reshape(shape),
            terminated=np.frombuffer(blob(b.terminated), np.bool_).reshape(shape),
            truncated=np.frombuffer(blob(b.truncated), np.bool_).reshape(shape),
            active=np.frombuffer(blob(b.active), np.bool_).reshape(shape),
            present=np.frombuffer(blob(b.present), np.bool_).reshape(shape),
            autoreset=np.frombuffer(blob(b.autoreset), np.bool_),
            episodes=[metrics_to_dict(m) for m in b.episodes] if len(b.episodes) else [],
            state=tensor_to_numpy(b.state, frames) if b.HasField("state") else None)

    @staticmethod
    def from_record(b: "pb.Batch", record: np.ndarray, layout: PackedLayout,
                    env_ids: np.ndarray) -> "Batch":
        """A batch whose arrays are the fields of a packed blob viewed as one record (plain
        ndarrays even where the record is of a subclass)."""
        if type(record) is not np.ndarray:
            # One plain view for all the fields. Each field's base is that view, and the view's
            # the record (numpy stops collapsing a chain of views where the type changes),
            # which holds the slot while any of them lives.
            record = record.view(np.ndarray)
        return Batch(env_ids, record["obs"], record["reward"], record["terminated"],
                     record["truncated"], record["active"], record["present"],
                     record["autoreset"],
                     [metrics_to_dict(m) for m in b.episodes] if len(b.episodes) else [],
                     record["state"] if layout.with_state else None)

    @staticmethod
    def decode_packed(b: "pb.Batch", layout: PackedLayout, env_ids: np.ndarray,
                      frames: Sequence) -> "Batch":
        """Decodes a packed_tensors batch: every array views the blob (Batch.packed, or the one
        frame a large blob travels in) at the place the layout computes, without reading the
        Tensors (a test checks them against from_proto)."""
        if frames:
            blob = frames[0].buffer.toreadonly() if len(frames) == 1 else None
        else:
            blob = b.packed  # bytes: its data is 16-byte aligned
        if blob is None or len(blob) != layout.size:
            got = [len(f) for f in frames] if frames else len(blob)
            raise AtcsimError("PROTOCOL", f"a packed batch of {len(env_ids)} envs needs a blob "
                              f"of {layout.size} bytes, got {got}")
        record = np.ndarray((), layout.dtype, blob)
        obs = record["obs"]
        if frames and not (obs.flags.aligned and (
                not layout.with_state or record["state"].flags.aligned)):
            # ZeroMQ may hand a frame over at any address; a copy (bytes data is 16-byte
            # aligned, like Batch.packed's) is cheaper than misaligned float arrays downstream.
            record = np.ndarray((), layout.dtype, bytes(blob))
        return Batch.from_record(b, record, layout, env_ids)

    @staticmethod
    def from_proto(b: "pb.Batch", frames: Sequence = (), blob: Optional[bytes] = None) -> "Batch":
        """Decodes any batch from what its Tensors say (dtype, shape, frame, offset); ``blob``
        stands for Batch.packed (the bytes of a reply slot, for one)."""
        packed = b.packed if blob is None else blob

        def array(t):
            return tensor_to_numpy(t, frames, packed)

        return Batch(
            env_ids=np.array(b.env_ids, dtype=np.int64), obs=array(b.obs),
            reward=array(b.reward), terminated=array(b.terminated).view(bool),
            truncated=array(b.truncated).view(bool), active=array(b.active).view(bool),
            present=array(b.present).view(bool), autoreset=array(b.autoreset).view(bool),
            episodes=[metrics_to_dict(m) for m in b.episodes],
            state=array(b.state) if b.HasField("state") else None)


def close_quietly(pool: Optional["RemotePool"], connection, server) -> None:
    """Closes an env's pool, connection and private server, in that order, ignoring a server
    that is already gone (envs call it from close() and __del__)."""
    try:
        if pool is not None:
            pool.close()
    except Exception:
        pass
    if connection is not None:
        connection.close()
    if server is not None:
        server.stop()


class RemotePool:
    """``num_envs`` envs of one config on the server behind ``connection``."""

    def __init__(self, connection: Connection, config: ConfigLike, num_envs: int,
                 seeds: Optional[Sequence[int]] = None, base_seed: int = 0,
                 with_state: bool = False, layout: str = "packed",
                 shared_memory: Optional[bool] = None,
                 shared_memory_slots: int = DEFAULT_SHARED_MEMORY_SLOTS):
        """``layout``: how batch tensors travel. "packed" (the default): all in one blob, inside
        the message under 32 KiB and else in a frame after it, which the arrays view in place;
        "frames": tensors of 32 KiB or more in frames of their own; "inline": every tensor inside
        the message (single-frame replies, for clients that read no multipart messages).

        ``shared_memory``: a packed pool's large replies written by the server into reply slots
        that this process maps, and viewed there, instead of sent through the socket (a server
        on this machine, run by this user). None (the default): on when the endpoint is
        local (``endpoint_is_local``) and the mapping works, else the socket; True: required
        (an error if the server cannot make the slots or this process cannot map them);
        False: off. ``shared_memory_slots``: how many replies can be in flight in slots."""
        if layout not in _LAYOUTS:
            raise ValueError(f"layout={layout!r}: one of {_LAYOUTS}")
        if shared_memory and layout != "packed":
            raise ValueError(f"shared_memory needs layout='packed', not {layout!r}")
        self.connection = connection
        self._closed = True  # until the server has made the pool
        self.shared_slots: Optional[SharedSlots] = None
        want_shared = layout == "packed" and (endpoint_is_local(connection.endpoint)
                                              if shared_memory is None else bool(shared_memory))
        request = pb.MakeRequest(config=config_to_proto(config), num_envs=num_envs,
                                 base_seed=base_seed, with_state=with_state,
                                 tensor_frames=layout == "frames",
                                 packed_tensors=layout == "packed",
                                 shared_memory_slots=shared_memory_slots if want_shared else 0)
        if seeds is not None:
            request.seeds.extend(int(s) for s in seeds)
        try:
            made = connection.call("make", request)
        except AtcsimError as error:
            if (shared_memory is not None or not want_shared
                    or error.field != "make.shared_memory_slots"
                    or error.code not in ("RESOURCE_EXHAUSTED", "UNAVAILABLE")):
                raise
            # Auto: a server that cannot give shared memory (its cap, a full /dev/shm) still
            # serves the pool over the socket. A bad slot count is the caller's to fix.
            request.shared_memory_slots = 0
            made = connection.call("make", request)
        self.pool_id = made.pool_id
        self._closed = False
        if want_shared:
            self.shared_slots = self._map_slots(made, required=bool(shared_memory))
        self.num_envs = num_envs
        self.spec = EnvSpec.from_proto(made.spec)
        self.layout = layout
        self.with_state = with_state
        self._packed_layouts: Dict[int, PackedLayout] = {}  # by batch size
        # The compiled decoders of packed replies by batch size; None: protobuf decodes all.
        self._packed_replies: Optional[Dict[int, Any]] = (
            {} if layout == "packed" and COMPILED_DECODE and _wire is not None else None)
        self._slot_of: Dict[int, int] = {}  # the reply slot of each request in flight with one
        # The env ids each request in flight asked for, to decode its batch without reading
        # them back.
        self._all_ids = np.arange(num_envs, dtype=np.int64)
        self._all_ids.flags.writeable = False  # every full batch's info["env_ids"]
        self._ids_in_flight: Dict[int, np.ndarray] = {}
        self._step_encoder = StepEncoder(
            self.pool_id, (num_envs, self.spec.num_agents, self.spec.action_dim))
        self._subset_encoders: Dict[tuple, tuple] = {}  # see _encoder_for
        # The compiled decoder of a whole-pool step's reply where ``step`` may take it in one
        # round trip (Connection.round_trip_packed): the reply comes on the socket, not in a
        # slot, and the encoder can splice. It makes the Batch itself (a Python call fewer).
        self._whole_step_decoder = None
        if (self._packed_replies is not None and self._step_encoder.usable and
                self._packed_reply(num_envs) is not None and  # None: a blob in a frame
                (self.shared_slots is None or
                 self._packed_layout(num_envs).size < SHARED_MEMORY_MIN_BYTES)):
            layout = self._packed_layout(num_envs)
            constants = (("env_ids", self._all_ids),) + (() if self.with_state else
                                                         (("state", None),))
            self._whole_step_decoder = _wire.PackedReply(
                layout.size, layout.fields,
                batch=(Batch, layout.NAMES[:len(layout.fields)] + ("episodes",), constants))

    def _map_slots(self, made: "pb.MakeResponse", required: bool) -> Optional[SharedSlots]:
        """Maps the slots the server made; None where it made none or they cannot be mapped
        and shared memory was not required (the replies then come on the socket)."""
        if not made.HasField("shared_memory"):
            problem = "the server made no shared memory (it predates the capability)"
        else:
            try:
                return SharedSlots(made.shared_memory)
            except OSError as error:
                problem = (f"cannot map the pool's shared memory {made.shared_memory.name}: "
                           f"{error} (the client must run on the server's machine, as its user)")
        if required:
            self.close()
            raise AtcsimError("UNAVAILABLE", problem + "; make the env with shared_memory=False")
        return None

    def _take_slot(self, num_envs: int) -> Optional[int]:
        """A slot for a request of ``num_envs`` envs, or None: the socket for a small batch,
        for a pool without slots and while every slot is held."""
        if self.shared_slots is None or not 0 < num_envs <= self.num_envs:
            return None
        if self._packed_layout(num_envs).size < SHARED_MEMORY_MIN_BYTES:
            return None
        return self.shared_slots.take()

    def _sent(self, request_id: int, ids: np.ndarray, slot: Optional[int]) -> int:
        self._ids_in_flight[request_id] = ids
        if slot is not None:
            self._slot_of[request_id] = slot
        return request_id

    def _give_back(self, slot: Optional[int]) -> None:
        if slot is not None:
            self.shared_slots.give_back(slot)

    def reset_async(self, env_ids: Optional[Sequence[int]] = None,
                    seeds: Optional[Sequence[int]] = None, scenario_set: Optional[str] = None,
                    scenario_indices: Optional[Sequence[int]] = None) -> int:
        """Sends a reset; returns the request id for ``wait``."""
        request = pb.ResetRequest(pool_id=self.pool_id)
        ids = self._all_ids
        if env_ids is not None:
            request.env_ids.extend(int(i) for i in env_ids)
            ids = np.array(request.env_ids, dtype=np.int64)
        if seeds is not None:
            request.seeds.extend(int(s) for s in seeds)
        if scenario_set is not None:
            request.scenario_set = scenario_set
            request.scenario_indices.extend(int(i) for i in scenario_indices or ())
        slot = self._take_slot(len(ids))
        try:
            return self._sent(self.connection.send("reset", request, slot), ids, slot)
        except BaseException:
            self._give_back(slot)
            raise

    def step_async(self, actions: np.ndarray, env_ids: Optional[Sequence[int]] = None) -> int:
        """Sends a step with actions [B, A, action_dim]; returns the request id for ``wait``."""
        a = actions if type(actions) is np.ndarray else np.asarray(actions)
        if a.dtype != _F32:
            a = a.astype(_F32)
        if env_ids is None:
            encoder, ids = self._step_encoder, self._all_ids
        else:
            encoder, ids = self._encoder_for(env_ids)
        slot = self._take_slot(len(ids) if ids is not None else 0)  # no slot for odd ids
        try:
            return self._send_step(a, env_ids, encoder, ids, slot)
        except BaseException:
            self._give_back(slot)
            raise

    def _send_step(self, a: np.ndarray, env_ids, encoder: Optional[StepEncoder], ids,
                   slot: Optional[int]) -> int:
        # tobytes() writes C order whatever the array's strides.
        if encoder is not None and a.shape == encoder.shape and encoder.usable:
            return self._sent(self.connection.send_encoded(encoder, a.tobytes(), slot), ids, slot)
        # Wrong shapes and ids no encoder takes (which the server or protobuf names in its
        # error) take the message path: a fresh message filled in place. Reusing one would keep
        # every old actions blob in the message's arena (upb frees it only with the message).
        request = pb.Request()
        step = request.step
        step.pool_id = self.pool_id
        ids = self._all_ids
        if env_ids is not None:
            step.env_ids.extend([int(i) for i in env_ids])
            ids = np.array(step.env_ids, dtype=np.int64)
        tensor = step.actions
        tensor.dtype = pb.FLOAT32
        tensor.shape.extend(a.shape)
        tensor.data = a.tobytes()
        if slot is not None:
            request.reply_slot = slot
        return self._sent(self.connection.send_request(request), ids, slot)

    def _encoder_for(self, env_ids):
        """The step encoder of these env ids and the ids as a read-only int64 array, cached by
        the ids' bytes (a learner steps the same few subsets again and again); (None, None) for
        ids the message path should handle, so that its errors name them."""
        ids = env_ids if type(env_ids) is np.ndarray else np.asarray(env_ids)
        if ids.ndim != 1 or ids.dtype.kind not in "iu" or not len(ids):
            return None, None
        key = (ids.dtype.str, ids.tobytes())
        hit = self._subset_encoders.get(key)
        if hit is None:
            try:
                encoder = StepEncoder(self.pool_id, (len(ids),) + self._step_encoder.shape[1:],
                                      ids)
            except (ValueError, TypeError, OverflowError):  # not uint32: the message path says
                return None, None
            frozen = ids.astype(np.int64)
            frozen.flags.writeable = False
            if len(self._subset_encoders) >= _MAX_SUBSET_ENCODERS:
                self._subset_encoders.clear()
            hit = self._subset_encoders[key] = (encoder, frozen)
        return hit

    def wait(self, request_id: int) -> Batch:
        """Waits for a reset or step sent with the *_async calls."""
        try:
            if self._packed_replies is not None and request_id not in self._slot_of:
                ids = self._ids_in_flight.get(request_id)
                decoder = None if ids is None else self._packed_reply(len(ids))
                if decoder is not None:
                    arrays = self.connection.recv_packed(request_id, decoder)
                    if arrays is not None:  # the common reply, decoded in one call
                        del self._ids_in_flight[request_id]
                        return Batch(ids, *arrays[:7], arrays[-1],
                                     arrays[7] if self.with_state else None)
            body, frames = self.connection.recv_with_frames(request_id)
        except AtcsimTimeout:
            raise  # still in flight (and its slot held): a later wait may get it
        except Exception:
            self._ids_in_flight.pop(request_id, None)
            self._give_back(self._slot_of.pop(request_id, None))
            raise
        slot = self._slot_of.pop(request_id, None)
        ids = self._ids_in_flight.pop(request_id, None)
        try:
            return self.decode(body, ids, frames, slot)
        finally:
            self._give_back(slot)  # a slot its arrays view comes back when they go

    def decode(self, body: "pb.Batch", env_ids: Optional[np.ndarray], frames: Sequence,
               slot: Optional[int] = None) -> Batch:
        """Decodes a reset or step reply of this pool that asked for ``env_ids`` (None: read
        them off the message) and named reply slot ``slot``, the fast way its layout allows."""
        if body.HasField("shared_slot"):
            if slot is None or body.shared_slot != slot:
                raise AtcsimError("PROTOCOL", f"a reply in slot {body.shared_slot} to a request "
                                  f"that named {slot}")
            if env_ids is None:
                return Batch.from_proto(body, (), self.shared_slots.read(slot))
            layout = self._packed_layout(len(env_ids))
            return Batch.from_record(body, self.shared_slots.record(slot, layout.dtype), layout,
                                     env_ids)
        if self.layout == "packed":
            if env_ids is None:
                return Batch.from_proto(body, frames)
            return Batch.decode_packed(body, self._packed_layout(len(env_ids)), env_ids, frames)
        return Batch.decode(body, self.spec, env_ids, frames)

    def _packed_layout(self, num_envs: int) -> PackedLayout:
        layout = self._packed_layouts.get(num_envs)
        if layout is None:  # one per batch size seen, at most num_envs
            layout = self._packed_layouts[num_envs] = PackedLayout(
                self.spec, num_envs, self.with_state)
        return layout

    def _packed_reply(self, num_envs: int):
        """The compiled decoder of a reply of ``num_envs`` envs; None for a blob that comes in a
        frame, which it would decline."""
        decoder = self._packed_replies.get(num_envs, False)
        if decoder is False:  # one per batch size seen, like the layouts
            layout = self._packed_layout(num_envs)
            decoder = self._packed_replies[num_envs] = (
                _wire.PackedReply(layout.size, layout.fields)
                if layout.size < TENSOR_FRAME_MIN_BYTES else None)
        return decoder

    def reset(self, **kwargs) -> Batch:
        """Resets envs and waits; see ``reset_async`` for the arguments."""
        return self.wait(self.reset_async(**kwargs))

    def step(self, actions: np.ndarray, env_ids: Optional[Sequence[int]] = None) -> Batch:
        """Steps envs and waits."""
        decoder = self._whole_step_decoder
        if decoder is not None and env_ids is None:
            # The common case in as few calls as it takes. Actions that are not a float32,
            # C-contiguous ndarray of the pool's shape are not sent (None), and take the general
            # path; what the decoder declines (an error, another request's reply) is waited for
            # and decoded as any reply is.
            sent = self.connection.round_trip_packed(self._step_encoder, actions, decoder)
            if sent is not None:
                request_id, batch = sent
                if batch is not None:
                    return batch
                self._ids_in_flight[request_id] = self._all_ids
                return self.wait(request_id)
        return self.wait(self.step_async(actions, env_ids))

    def policy_actions(self, policy: str, env_ids: Optional[Sequence[int]] = None) -> np.ndarray:
        """The joint actions [B, A, action_dim] that a policy the server runs (one of the
        hello's ``policies``, e.g. "mvp") takes now in ``env_ids`` (None: every env); each must
        have an episode in progress. Step them as any actions."""
        request = pb.PolicyRequest(pool_id=self.pool_id, policy=policy)
        if env_ids is not None:
            request.env_ids.extend(int(i) for i in env_ids)
        body = self.connection.call("policy", request)
        return tensor_to_numpy(body.actions).copy()

    def close(self, timeout_s: float = 5.0) -> None:
        """Frees the pool on the server (idempotent). A short timeout: a server that is gone
        must not stall the learner's shutdown (its idle timeout reclaims the pool anyway)."""
        if not self._closed:
            self._closed = True
            if self.shared_slots is not None:
                self.shared_slots.close()
            request_id = self.connection.send("close", pb.CloseRequest(pool_id=self.pool_id))
            self.connection.recv(request_id, timeout_s=timeout_s)

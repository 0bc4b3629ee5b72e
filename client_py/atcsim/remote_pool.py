"""A pool of envs on a server: make, reset, step (blocking or pipelined), close."""

from __future__ import annotations

import mmap
import os
import weakref
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from atcsim._proto import pb
from atcsim.connection import Connection
from atcsim.errors import AtcsimError, AtcsimTimeout
from atcsim.spec import ConfigLike, EnvSpec, config_to_proto

_F32 = np.dtype("<f4")
_BOOL = np.dtype(np.bool_)
# Reply slots a pool asks for when shared memory is on: a request in flight holds one, and so do
# the arrays of its reply while any lives; a request sent while all are held gets its reply on
# the socket.
DEFAULT_SHARED_MEMORY_SLOTS = 4
_LOCAL_HOSTS = ("127.", "localhost", "[::1]")
# Batches whose blob is smaller than this take the socket even in a shared-memory pool: a small
# frame costs less than a slot's bookkeeping (docs/benchmarks.md).
SHARED_MEMORY_MIN_BYTES = 32 << 10
# Request objects kept per pool for env id subsets; past this many the cache starts over.
_MAX_SUBSET_REQUESTS = 64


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

    def close(self) -> None:
        """Unmaps the slots (left to the garbage collector while an array still views them)."""
        try:
            self._map.close()
        except BufferError:
            pass


class BlobLayout:
    """Where each array of the blob of a batch of ``num_envs`` envs lies: the order and 16-byte
    alignment atcsim.v2.Batch fixes, with the spec's shapes. ``dtype`` is the whole blob as one
    numpy record whose fields are the arrays: one array over the blob and a field lookup per
    array is the cheapest way numpy has to make the views."""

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
    def from_record(b: "pb.Batch", record: np.ndarray, layout: BlobLayout,
                    env_ids: np.ndarray) -> "Batch":
        """A batch whose arrays are the fields of a blob viewed as one record (plain ndarrays
        even where the record is of a subclass); read-only."""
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
    def from_blob(b: "pb.Batch", blob, layout: BlobLayout, env_ids: np.ndarray) -> "Batch":
        """Decodes a batch whose blob came as the reply's second frame (a ``zmq.Frame``): every
        array views it in place, read-only, at the place the layout computes."""
        if blob is None or len(blob) != layout.size:
            got = "none" if blob is None else f"{len(blob)} bytes"
            raise AtcsimError("PROTOCOL", f"a batch of {len(env_ids)} envs needs a blob of "
                              f"{layout.size} bytes, got {got}")
        buffer = blob.buffer.toreadonly()
        record = np.ndarray((), layout.dtype, buffer)
        if not (record["obs"].flags.aligned and
                (not layout.with_state or record["state"].flags.aligned)):
            # ZeroMQ may hand a frame over at any address; a copy (bytes data is 16-byte
            # aligned) is cheaper than misaligned float arrays downstream.
            record = np.ndarray((), layout.dtype, bytes(buffer))
        return Batch.from_record(b, record, layout, env_ids)


def remake(cls, init_args: Dict[str, Any]):
    """Unpickles an env: a fresh one from its constructor's arguments (``__reduce__``)."""
    args = dict(init_args)
    return cls(args.pop("config"), **args)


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
                 with_state: bool = False, shared_memory: Optional[bool] = None,
                 shared_memory_slots: int = DEFAULT_SHARED_MEMORY_SLOTS):
        """``shared_memory``: large replies written by the server into reply slots that this
        process maps, and viewed there, instead of sent through the socket (a server on this
        machine, run by this user). None (the default): on when the endpoint is local
        (``endpoint_is_local``) and the mapping works, else the socket; True: required (an
        error if the server cannot make the slots or this process cannot map them); False:
        off. ``shared_memory_slots``: how many replies can be in flight in slots."""
        self.connection = connection
        self._closed = True  # until the server has made the pool
        self.shared_slots: Optional[SharedSlots] = None
        want_shared = (endpoint_is_local(connection.endpoint) if shared_memory is None
                       else bool(shared_memory))
        request = pb.MakeRequest(config=config_to_proto(config), num_envs=num_envs,
                                 base_seed=base_seed, with_state=with_state,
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
        self.with_state = with_state
        self._layouts: Dict[int, BlobLayout] = {}  # by batch size
        self._slot_of: Dict[int, int] = {}  # the reply slot of each request in flight with one
        # The env ids each request in flight asked for, to decode its batch without reading
        # them back.
        self._all_ids = np.arange(num_envs, dtype=np.int64)
        self._all_ids.flags.writeable = False  # every full batch's info["env_ids"]
        self._ids_in_flight: Dict[int, np.ndarray] = {}
        # A step request per set of env ids, sent again under each new id (only the id and the
        # reply slot change): building and serialising a fresh message per step is the
        # client's largest cost in a single env's round trip.
        self._whole_step = self._step_request(None)
        self._subset_steps: Dict[tuple, tuple] = {}  # see _step_request_for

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
        if self._layout(num_envs).size < SHARED_MEMORY_MIN_BYTES:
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
        """Sends a step with actions [B, A, action_dim]; returns the request id for ``wait``.
        The actions go as they are, float32 in C order; the server checks their size and
        values."""
        a = actions if type(actions) is np.ndarray else np.asarray(actions)
        # A copy: a large frame goes without one more, and the caller may change its array
        # before ZeroMQ's I/O thread has sent it. tobytes() writes C order whatever the strides.
        payload = (a if a.dtype == _F32 else a.astype(_F32)).tobytes()
        request, ids = (self._whole_step, self._all_ids) if env_ids is None else (
            self._step_request_for(env_ids))
        slot = self._take_slot(len(ids))
        if slot is None:
            request.ClearField("reply_slot")
        else:
            request.reply_slot = slot
        try:
            return self._sent(self.connection.send_request(request, payload), ids, slot)
        except BaseException:
            self._give_back(slot)
            raise

    def _step_request(self, env_ids) -> "pb.Request":
        request = pb.Request()
        request.step.pool_id = self.pool_id
        if env_ids is not None:
            request.step.env_ids.extend(env_ids)
        return request

    def _step_request_for(self, env_ids):
        """The step request of these env ids and the ids as a read-only int64 array, cached by
        the ids' bytes (a learner steps the same few subsets again and again). Ids protobuf
        cannot hold (negative, too large, not integers) raise here."""
        ids = env_ids if type(env_ids) is np.ndarray else np.asarray(env_ids)
        if ids.ndim != 1 or not len(ids):
            # An empty list would mean every env on the wire.
            raise ValueError(f"env_ids must be a non-empty list of env ids (None: every env), "
                             f"not {env_ids!r}")
        key = (ids.dtype.str, ids.tobytes())
        hit = self._subset_steps.get(key)
        if hit is None:
            try:
                request = self._step_request([int(i) for i in ids])
            except (ValueError, TypeError, OverflowError) as error:
                raise ValueError(f"env_ids={ids.tolist()!r}: {error}") from None
            frozen = np.array(request.step.env_ids, dtype=np.int64)
            frozen.flags.writeable = False
            if len(self._subset_steps) >= _MAX_SUBSET_REQUESTS:
                self._subset_steps.clear()
            hit = self._subset_steps[key] = (request, frozen)
        return hit

    def wait(self, request_id: int) -> Batch:
        """Waits for a reset or step sent with the *_async calls (or a set_state)."""
        try:
            body, blob = self.connection.recv_with_blob(request_id)
        except AtcsimTimeout:
            raise  # still in flight (and its slot held): a later wait may get it
        except Exception:
            self._ids_in_flight.pop(request_id, None)
            self._give_back(self._slot_of.pop(request_id, None))
            raise
        slot = self._slot_of.pop(request_id, None)
        ids = self._ids_in_flight.pop(request_id, None)
        try:
            return self.decode(body, ids, blob, slot)
        finally:
            self._give_back(slot)  # a slot its arrays view comes back when they go

    def decode(self, body: "pb.Batch", env_ids: np.ndarray, blob,
               slot: Optional[int] = None) -> Batch:
        """Decodes a reset, step or set_state reply of this pool that asked for ``env_ids`` and
        named reply slot ``slot``: its arrays view the blob, in the slot or in the reply's
        second frame."""
        if body.num_envs != len(env_ids):
            raise AtcsimError("PROTOCOL", f"a reply of {body.num_envs} envs to a request for "
                              f"{len(env_ids)}")
        layout = self._layout(len(env_ids))
        if body.HasField("shared_slot"):
            if slot is None or body.shared_slot != slot:
                raise AtcsimError("PROTOCOL", f"a reply in slot {body.shared_slot} to a request "
                                  f"that named {slot}")
            return Batch.from_record(body, self.shared_slots.record(slot, layout.dtype), layout,
                                     env_ids)
        return Batch.from_blob(body, blob, layout, env_ids)

    def _layout(self, num_envs: int) -> BlobLayout:
        layout = self._layouts.get(num_envs)
        if layout is None:  # one per batch size seen, at most num_envs
            layout = self._layouts[num_envs] = BlobLayout(self.spec, num_envs, self.with_state)
        return layout

    def reset(self, **kwargs) -> Batch:
        """Resets envs and waits; see ``reset_async`` for the arguments."""
        return self.wait(self.reset_async(**kwargs))

    def step(self, actions: np.ndarray, env_ids: Optional[Sequence[int]] = None) -> Batch:
        """Steps envs and waits."""
        return self.wait(self.step_async(actions, env_ids))

    def policy_actions(self, policy: str, env_ids: Optional[Sequence[int]] = None) -> np.ndarray:
        """The joint actions [B, A, action_dim] that a policy the server runs (one of the
        hello's ``policies``, e.g. "mvp") takes now in ``env_ids`` (None: every env); each must
        have an episode in progress. Step them as any actions."""
        request = pb.PolicyRequest(pool_id=self.pool_id, policy=policy)
        if env_ids is not None:
            request.env_ids.extend(int(i) for i in env_ids)
        body, blob = self.connection.recv_with_blob(self.connection.send("policy", request))
        shape = (body.num_envs, self.spec.num_agents, self.spec.action_dim)
        if blob is None or len(blob) != 4 * int(np.prod(shape)):
            raise AtcsimError("PROTOCOL", f"policy actions of shape {shape} need "
                              f"{4 * int(np.prod(shape))} bytes, got "
                              f"{'none' if blob is None else len(blob)}")
        return np.frombuffer(blob.buffer, _F32).reshape(shape).copy()

    def get_state(self, env_ids: Optional[Sequence[int]] = None) -> List[bytes]:
        """Snapshots of ``env_ids`` (None: every env), one per env in order: opaque bytes that
        ``set_state`` puts back into an env of a pool of the same config (capability
        "snapshots")."""
        request = pb.GetStateRequest(pool_id=self.pool_id)
        if env_ids is not None:
            request.env_ids.extend(int(i) for i in env_ids)
        return list(self.connection.call("get_state", request).states)

    def set_state(self, states: Sequence[bytes],
                  env_ids: Optional[Sequence[int]] = None) -> Batch:
        """Puts snapshots (``get_state``'s bytes, one per env id; None: every env) into envs,
        which then step as the ones they were taken from, and returns what their last step left,
        as a reset's batch (rewards and flags zero). Snapshots of another config or version, or
        damaged ones, are refused naming ``states[b]``, and no env changes."""
        request = pb.SetStateRequest(pool_id=self.pool_id)
        ids = self._all_ids
        if env_ids is not None:
            request.env_ids.extend(int(i) for i in env_ids)
            ids = np.array(request.env_ids, dtype=np.int64)
        for b, state in enumerate(states):
            if not isinstance(state, (bytes, bytearray, memoryview)):
                raise TypeError(f"states[{b}] must be bytes from get_state, not "
                                f"{type(state).__name__}")
            request.states.append(bytes(state))
        slot = self._take_slot(len(ids))
        try:
            request_id = self._sent(self.connection.send("set_state", request, slot), ids, slot)
        except BaseException:
            self._give_back(slot)
            raise
        return self.wait(request_id)

    def close(self, timeout_s: float = 5.0) -> None:
        """Frees the pool on the server (idempotent). A short timeout, and never longer than
        the connection's: a server that is gone must not stall the learner's shutdown (its idle
        timeout reclaims the pool anyway)."""
        if not self._closed:
            self._closed = True
            if self.shared_slots is not None:
                self.shared_slots.close()
            request_id = self.connection.send("close", pb.CloseRequest(pool_id=self.pool_id))
            self.connection.recv(request_id, timeout_s=min(timeout_s, self.connection.timeout_s))

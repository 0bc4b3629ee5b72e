"""Replies in shared memory (MakeRequest.shared_memory_slots): the same batches as the socket,
slots held while arrays view them, nothing left in /dev/shm, and clear errors."""

import os

import numpy as np
import pytest

import atcsim
from atcsim._proto import pb
from atcsim.connection import Connection
from atcsim.remote_pool import RemotePool, endpoint_is_local

FIELDS = ("env_ids", "obs", "reward", "terminated", "truncated", "active", "present",
          "autoreset", "state")


def shm_path(name):
    return "/dev/shm/" + name.lstrip("/")


def assert_same(a, b):
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        if x is None or y is None:  # state, in pools made without it
            assert x is None and y is None, name
            continue
        assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), name
    assert a.episodes == b.episodes


@pytest.mark.parametrize("aircraft,envs", [(5, 4), (20, 32)])
def test_shared_memory_gives_the_socket_batches(server, aircraft, envs):
    """A pool whose replies come in shared memory sees what a socket pool of the same seeds
    sees: large blobs (viewed in their slot) and small ones (on the socket even here), full and
    partial batches, two requests in flight read out of order, episodes that end and
    autoresets."""
    conn = Connection(server.endpoint, timeout_s=30)
    config = {"env": "PA", "num_aircraft": aircraft}
    shared = RemotePool(conn, config, envs, base_seed=3, with_state=True, shared_memory=True)
    socket = RemotePool(conn, config, envs, base_seed=3, with_state=True, shared_memory=False)
    assert shared.shared_slots is not None and socket.shared_slots is None
    assert_same(shared.reset(), socket.reset())
    rng = np.random.default_rng(5)
    half = envs // 2
    first, second = list(range(half)), list(range(half, envs))
    ended = 0
    for k in range(400 if aircraft < 10 else 120):
        actions = rng.uniform(-1, 1, (envs, aircraft, 1)).astype(np.float32)
        if k % 3 == 0:
            assert_same(shared.step(actions), socket.step(actions))
            continue
        a = shared.step_async(actions[:half], first)
        b = shared.step_async(actions[half:], second)
        want_a, want_b = socket.step(actions[:half], first), socket.step(actions[half:], second)
        got_b, got_a = shared.wait(b), shared.wait(a)  # out of order
        assert_same(got_a, want_a)
        assert_same(got_b, want_b)
        ended += len(got_a.episodes) + len(got_b.episodes)
        assert not got_a.obs.flags.writeable and not got_a.state.flags.writeable
        assert got_a.obs.flags.aligned and got_a.state.flags.aligned
    assert ended > 0 or aircraft >= 10
    # Only the big pool's batches (full and half: 16 envs of 20 aircraft are 47 KB) use slots.
    assert (shared.shared_slots.viewed > 0) == (aircraft >= 10)
    shared.close()
    socket.close()
    conn.close()


def test_arrays_hold_their_slot_until_they_go(server):
    """A viewed batch holds its slot while any of its arrays lives, so a learner that keeps
    observations never sees them change; with every slot held, replies come on the socket;
    dropping the arrays frees the slots."""
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 20}, 16, endpoint=server.endpoint,
                            seed=4, shared_memory=True)
    ref = atcsim.vector_env({"env": "SA", "num_aircraft": 20}, 16, endpoint=server.endpoint,
                            seed=4, shared_memory=False)
    slots = env._pool.shared_slots
    assert slots.slots == 4
    env.reset()
    ref.reset()
    env.last_batch = None  # the env keeps its latest batch, and with it that batch's slot
    base = slots.viewed  # the reset's
    kept, copies = [], []
    rng = np.random.default_rng(2)
    for k in range(8):
        actions = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, reward, *_ = env.step(actions)
        env.last_batch = None
        want, want_reward, *_ = ref.step(actions)
        assert np.array_equal(obs, want) and np.array_equal(reward, want_reward)
        kept.append(obs[3])  # a view of a view still holds the slot
        copies.append(want[3].copy())
        del obs, reward
        assert slots.viewed - base == min(k + 1, 4)  # the fifth reply on comes on the socket
    for view, copy in zip(kept, copies):
        assert np.array_equal(view, copy)  # eight steps later, unchanged
    assert not slots._free
    kept.clear()
    assert sorted(slots._free) == [0, 1, 2, 3]
    obs, *_ = env.step(env.no_action())
    assert slots.viewed - base == 5
    env.close()
    ref.close()


def test_the_name_goes_at_the_first_reply_and_nothing_is_left(server_factory):
    """The object is unlinked once the client has named a slot (a server killed later leaves
    nothing in /dev/shm), and when a pool closes before that."""
    server = server_factory()
    conn = Connection(server.endpoint, timeout_s=30)
    big = {"env": "SA", "num_aircraft": 20}  # a blob over SHARED_MEMORY_MIN_BYTES
    pool = RemotePool(conn, big, 16, shared_memory=True)
    name = pool.shared_slots.name
    assert os.path.exists(shm_path(name))
    pool.reset()
    assert not os.path.exists(shm_path(name))
    unused = RemotePool(conn, "SA", 2, shared_memory=True)
    assert os.path.exists(shm_path(unused.shared_slots.name))
    unused.close()
    assert not os.path.exists(shm_path(unused.shared_slots.name))
    left = RemotePool(conn, "SA", 2, shared_memory=True)
    assert os.path.exists(shm_path(left.shared_slots.name))
    server.stop()  # SIGTERM: a clean shutdown unlinks what is left
    assert not os.path.exists(shm_path(left.shared_slots.name))
    conn.close()


def test_default_is_shared_memory_where_the_server_is_local(server):
    assert endpoint_is_local("ipc:///tmp/x.sock") and endpoint_is_local("tcp://127.0.0.1:5")
    assert endpoint_is_local("tcp://localhost:5555") and endpoint_is_local("tcp://[::1]:9")
    assert not endpoint_is_local("tcp://10.1.2.3:5555")
    assert not endpoint_is_local("tcp://atcsim-server:5555")
    with atcsim.vector_env("SA", 2) as private:  # a private server on a local socket
        assert private._pool.shared_slots is not None
    env = atcsim.vector_env("SA", 2, endpoint=server.endpoint)
    assert env._pool.shared_slots is not None
    env.close()


def test_a_server_without_room_serves_the_socket_unless_shared_memory_is_required(
        server_factory):
    server = server_factory(extra_args=["--max-shared-memory-bytes", "0"])
    with pytest.raises(atcsim.AtcsimError) as refused:
        atcsim.vector_env("SA", 2, endpoint=server.endpoint, shared_memory=True)
    assert refused.value.code == "RESOURCE_EXHAUSTED"
    assert "--max-shared-memory-bytes" in refused.value.message
    assert refused.value.field == "make.shared_memory_slots"  # what the default falls back on
    env = atcsim.vector_env("SA", 2, endpoint=server.endpoint)  # the default falls back
    assert env._pool.shared_slots is None
    obs, _ = env.reset(seed=1)
    assert obs.shape[0] == 2
    env.close()


def test_a_bad_slot_count_is_an_error_even_by_default(server):
    """The default falls back to the socket only where the server has no shared memory to give,
    told by the status's field and code; a slot count it refuses is the caller's to fix, though
    its message names shared memory too."""
    conn = Connection(server.endpoint)
    with pytest.raises(atcsim.AtcsimError) as refused:
        RemotePool(conn, "SA", 2, shared_memory_slots=65)
    assert refused.value.code == "INVALID_ARGUMENT"
    assert refused.value.field == "make.shared_memory_slots"
    assert "make.shared_memory_slots=65" in refused.value.message
    pool = RemotePool(conn, "SA", 2, shared_memory_slots=64)  # the connection still serves
    assert pool.shared_slots is not None and pool.shared_slots.slots == 64
    pool.close()
    conn.close()


def test_slots_that_cannot_be_mapped_are_an_error_when_required(server, monkeypatch):
    """A client on another machine (here: one whose shm_open fails) gets an error naming the
    object and what to do when it asked for shared memory, and the socket by default."""
    import _posixshmem

    def refuse(*args, **kwargs):
        raise FileNotFoundError(2, "No such file or directory")

    monkeypatch.setattr(_posixshmem, "shm_open", refuse)
    with pytest.raises(atcsim.AtcsimError) as refused:
        atcsim.vector_env("SA", 2, endpoint=server.endpoint, shared_memory=True)
    assert refused.value.code == "UNAVAILABLE"
    assert "cannot map the pool's shared memory /atcsim-" in refused.value.message
    assert "shared_memory=False" in refused.value.message
    env = atcsim.vector_env("SA", 2, endpoint=server.endpoint)
    assert env._pool.shared_slots is None
    env.reset(seed=2)
    env.step(env.no_action())
    env.close()
    stats = Connection(server.endpoint).call("stats", pb.StatsRequest())
    assert stats.pools == 0  # the refused pool was closed


def test_bad_reply_slots_are_refused_and_change_nothing(server):
    """A slot out of range, a slot for a socket pool or on a request other than reset and step:
    each gets INVALID_ARGUMENT naming reply_slot, and the pools step on as before."""
    conn = Connection(server.endpoint, timeout_s=30)
    shared = RemotePool(conn, "SA", 2, base_seed=1, shared_memory=True)
    socket = RemotePool(conn, "SA", 2, base_seed=1, shared_memory=False)
    assert_same(shared.reset(), socket.reset())
    actions = np.zeros((2, shared.spec.num_agents, shared.spec.action_dim), np.float32)
    bad = [(shared, 4, "must be below the pool's 4 slots"), (shared, 2**31, "4 slots"),
           (socket, 0, "made without shared_memory_slots")]
    for pool, slot, why in bad:
        request_id = conn.send("step", pb.StepRequest(pool_id=pool.pool_id), reply_slot=slot,
                               payload=actions.tobytes())
        with pytest.raises(atcsim.AtcsimError) as refused:
            conn.recv(request_id)
        assert (refused.value.code, refused.value.field) == ("INVALID_ARGUMENT", "reply_slot")
        assert f"reply_slot={slot}" in refused.value.message and why in refused.value.message
    request_id = conn.send("stats", pb.StatsRequest(), reply_slot=0)
    with pytest.raises(atcsim.AtcsimError,
                       match="reset, step and set_state requests only") as refused:
        conn.recv(request_id)
    assert refused.value.field == "reply_slot"
    for _ in range(3):
        assert_same(shared.step(actions), socket.step(actions))
    shared.close()
    socket.close()


def test_small_batches_take_the_socket(server):
    """A batch whose blob is under SHARED_MEMORY_MIN_BYTES comes on the socket even in a
    shared-memory pool (cheaper there); a large one in a slot."""
    from atcsim.remote_pool import SHARED_MEMORY_MIN_BYTES

    pool = RemotePool(Connection(server.endpoint), {"env": "SA", "num_aircraft": 20}, 16,
                      shared_memory=True)
    assert pool._layout(16).size >= SHARED_MEMORY_MIN_BYTES > pool._layout(4).size
    slots = pool.shared_slots
    pool.reset()
    assert slots.viewed == 1
    actions = np.zeros((4, pool.spec.num_agents, pool.spec.action_dim), np.float32)
    small = pool.step(actions, [0, 5, 9, 12])
    assert slots.viewed == 1 and small.obs.shape[0] == 4
    pool.close()

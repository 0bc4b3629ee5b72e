"""The connection layer: what a request looks like on the wire, and errors that still name what
was wrong."""

import itertools

import numpy as np
import pytest
import zmq

import atcsim
from atcsim._proto import pb
from atcsim.connection import PROTOCOL_VERSION, Connection


def test_a_step_is_its_header_then_the_actions_frame_and_other_requests_one_frame():
    """Captured by a bare ROUTER: a step is two frames (a Request naming the pool and ids, then
    the actions' float32 bytes as given); anything else is the Request alone."""
    router = zmq.Context.instance().socket(zmq.ROUTER)
    router.setsockopt(zmq.LINGER, 0)
    port = router.bind_to_random_port("tcp://127.0.0.1")
    with Connection(f"tcp://127.0.0.1:{port}") as conn:
        actions = np.arange(24, dtype=np.float32).reshape(2, 6, 2)
        sent = conn.send("step", pb.StepRequest(pool_id=7, env_ids=[3, 1]), reply_slot=2,
                         payload=actions.data)
        assert router.poll(5000)
        identity, header, payload = router.recv_multipart()
        request = pb.Request.FromString(header)
        assert (request.protocol_version, request.request_id) == (PROTOCOL_VERSION, sent)
        assert request.WhichOneof("body") == "step" and request.reply_slot == 2
        assert (request.step.pool_id, list(request.step.env_ids)) == (7, [3, 1])
        assert payload == actions.tobytes()
        conn.send("stats", pb.StatsRequest())
        assert router.poll(5000)
        assert len(router.recv_multipart()) == 2  # the identity and the Request
    router.close(0)


def test_subset_steps_reuse_one_request_per_subset_and_keep_the_errors(server):
    """Steps of env id subsets send one cached request per subset (whatever sequence type names
    it, the cache bounded); ids the client or the server refuses raise as they should, and the
    pool keeps stepping."""
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 4}, 8, endpoint=server.endpoint, seed=1)
    env.reset()
    pool = env._pool
    half = env.no_action(4)
    for ids in ([0, 1, 2, 3], (0, 1, 2, 3), np.arange(4), [4, 5, 6, 7]):
        *_, info = env.step(half, env_ids=ids)
        assert list(info["env_ids"]) == list(ids) and not info["env_ids"].flags.writeable
    assert len(pool._subset_steps) == 2  # list, tuple and int64 array share a key
    with pytest.raises(ValueError, match=r"env_ids=\[0, 1, 2, -1\]"):
        env.step(half, env_ids=[0, 1, 2, -1])
    with pytest.raises(ValueError, match="non-empty"):
        env.step(half, env_ids=[])  # on the wire, no ids would mean every env
    with pytest.raises(atcsim.AtcsimError, match=r"env_ids\[3\]=8"):
        env.step(half, env_ids=[0, 1, 2, 8])
    with pytest.raises(atcsim.AtcsimError, match=r"env_ids\[3\].*appears twice"):
        env.step(half, env_ids=[0, 1, 2, 2])
    with pytest.raises(atcsim.AtcsimError, match="actions=96 bytes: must be 4 envs"):
        env.step(env.no_action(3), env_ids=[0, 1, 2, 3])
    # 28 pairs and 56 triples: more subsets than the cache holds.
    for ids in itertools.chain(*(itertools.combinations(range(8), n) for n in (2, 3))):
        env.step(env.no_action(len(ids)), env_ids=ids)
    assert 0 < len(pool._subset_steps) <= 64
    *_, info = env.step(half, env_ids=[7, 6, 5, 4])
    assert list(info["env_ids"]) == [7, 6, 5, 4]
    env.close()


def test_steps_get_the_servers_errors_and_actions_of_any_layout_are_sent_as_float32(server):
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 5}, 2, endpoint=server.endpoint, seed=3)
    twin = atcsim.vector_env({"env": "SA", "num_aircraft": 5}, 2, endpoint=server.endpoint,
                             seed=3)
    env.reset(), twin.reset()
    with pytest.raises(atcsim.AtcsimError, match="actions=40 bytes"):
        env.step(np.zeros((2, 5, 1), np.float32))
    bad = np.zeros((2, 5, 2), np.float32)
    bad[1, 3, 0] = np.nan
    with pytest.raises(atcsim.AtcsimError, match="nan"):
        env.step(bad)
    rng = np.random.default_rng(0)
    for _ in range(5):
        actions = rng.uniform(-1, 1, (2, 5, 2)).astype(np.float32)
        strided = np.asfortranarray(actions.astype(np.float64))  # converted, then sent
        got, want = env.step(strided), twin.step(actions)
        for a, b in zip(got[:4], want[:4]):
            assert np.array_equal(a, b)
    env.close(), twin.close()


def test_timeouts_per_call_and_by_default_raise_and_leave_the_request_in_flight():
    """Nobody answers on this endpoint: a receive gives up after the call's timeout, then after a
    changed default, each time with AtcsimTimeout, and the request can still be waited for."""
    import time
    import zmq
    from atcsim.connection import Connection
    from atcsim.errors import AtcsimTimeout

    silent = zmq.Context.instance().socket(zmq.ROUTER)
    port = silent.bind_to_random_port("tcp://127.0.0.1")
    conn = Connection(f"tcp://127.0.0.1:{port}", timeout_s=30)
    request_id = conn.send("stats", pb.StatsRequest())
    t0 = time.monotonic()
    with pytest.raises(AtcsimTimeout, match="within 0.05 s"):
        conn.recv(request_id, timeout_s=0.05)
    conn.timeout_s = 0.1
    with pytest.raises(AtcsimTimeout, match="within 0.1 s"):
        conn.recv(request_id)
    assert time.monotonic() - t0 < 5  # neither waited the 30 s it was made with
    identity, payload = silent.recv_multipart()  # the server side answers at last
    reply = pb.Response(request_id=request_id)
    reply.stats.pools = 7
    silent.send_multipart([identity, reply.SerializeToString()])
    assert conn.recv(request_id).pools == 7
    conn.close()
    silent.close()


def server_thread_cpus(pid):
    """{thread name/tid: its Cpus_allowed_list} for every thread of process ``pid``."""
    import os

    tasks = f"/proc/{pid}/task"
    allowed = {}
    for tid in os.listdir(tasks):
        with open(f"{tasks}/{tid}/status") as f:
            line = next(l for l in f if l.startswith("Cpus_allowed_list:"))
        with open(f"{tasks}/{tid}/comm") as f:
            allowed[f.read().strip() + "/" + tid] = line.split()[1]
    return allowed


def test_local_server_cpus_pin_every_server_thread():
    """LocalServer(cpus=...) passes --cpus: the serve loop, its worker and ZeroMQ's I/O thread
    and reaper keep to it, the ready line says so, and the envs it serves step as usual."""
    import os

    from atcsim import LocalServer
    from conftest import SERVER_BIN

    cpu = max(os.sched_getaffinity(0))
    server = LocalServer(bind="tcp://127.0.0.1:0", threads=2, binary=SERVER_BIN, cpus=[cpu])
    try:
        assert server.ready_fields["cpus"] == str(cpu)
        env = atcsim.vector_env({"env": "SA", "num_aircraft": 5}, 4, endpoint=server.endpoint)
        env.reset(seed=3)
        env.step(np.zeros(env.action_space.shape, np.float32))
        allowed = server_thread_cpus(server.process.pid)
        env.close()
        # The serve loop (which steps a share itself), the second worker, ZeroMQ's I/O thread
        # and its reaper.
        assert len(allowed) >= 4, allowed
        for name, cpus in allowed.items():
            assert cpus == str(cpu), allowed
    finally:
        server.stop()


def test_the_actions_frame_is_a_copy_the_caller_cannot_change(server, monkeypatch):
    """Actions of 64 KiB or more go to ZeroMQ without a copy of their own, and ZeroMQ's I/O
    thread reads them later: what the pool hands over must be its own bytes, not a view of the
    caller's array, which the caller may overwrite at once."""
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 5}, 2000, endpoint=server.endpoint,
                            seed=3, shared_memory=False)
    env.reset()
    sent = []
    send_request = env._connection.send_request

    def capture(request, payload=None):
        sent.append(payload)
        return send_request(request, payload)

    monkeypatch.setattr(env._connection, "send_request", capture)
    actions = np.random.default_rng(1).uniform(-1, 1, env.action_space.shape).astype(np.float32)
    assert actions.nbytes >= 1 << 16
    handle = env.step_async(actions)
    assert isinstance(sent[-1], bytes) and sent[-1] == actions.tobytes()
    actions[:] = np.nan
    env.step_wait(handle)  # stepped with the values as they were
    env.close()

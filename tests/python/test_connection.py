"""The connection layer: the spliced step encoding is protobuf's bytes, and errors still name
what was wrong when steps take the fast path."""

import itertools

import numpy as np
import pytest

import atcsim
from atcsim._proto import pb
from atcsim.connection import PROTOCOL_VERSION, StepEncoder, varint


def message_bytes(pool_id, request_id, actions, env_ids=None):
    request = pb.Request(protocol_version=PROTOCOL_VERSION, request_id=request_id)
    request.step.pool_id = pool_id
    if env_ids is not None:
        request.step.env_ids.extend(env_ids)
    request.step.actions.dtype = pb.FLOAT32
    request.step.actions.shape.extend(actions.shape)
    request.step.actions.data = actions.tobytes()
    return request.SerializeToString()


@pytest.mark.parametrize("pool_id,shape", [(1, (1, 20, 2)), (300, (64, 15, 3)), (2**40, (2, 1, 1))])
def test_step_encoder_writes_what_protobuf_writes(pool_id, shape):
    encoder = StepEncoder(pool_id, shape)
    assert encoder.usable and encoder.shape == shape
    rng = np.random.default_rng(pool_id % 1000)
    for request_id in (1, 127, 128, 16383, 16384, 2**35, 2**64 - 1):
        actions = rng.uniform(-1, 1, shape).astype(np.float32)
        assert encoder.encode(request_id, actions.tobytes()) == message_bytes(
            pool_id, request_id, actions)


@pytest.mark.parametrize("env_ids",
                         [[0], [5, 3, 9], list(range(64, 128)), [2**32 - 1, 0, 127, 128]])
def test_step_encoder_for_env_ids_writes_what_protobuf_writes(env_ids):
    shape = (len(env_ids), 7, 2)
    encoder = StepEncoder(300, shape, np.array(env_ids, dtype=np.uint64))
    assert encoder.usable
    actions = np.random.default_rng(len(env_ids)).uniform(-1, 1, shape).astype(np.float32)
    for request_id in (1, 128, 2**40):
        assert encoder.encode(request_id, actions.tobytes()) == message_bytes(
            300, request_id, actions, env_ids)


def test_subset_steps_reuse_one_encoder_per_subset_and_keep_the_errors(server):
    """Steps of env id subsets are spliced too, with one cached encoder per subset (whatever
    sequence type names it, the cache bounded); ids that protobuf or the server refuses still
    raise what they raised on the message path, and the pool keeps stepping."""
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 4}, 8, endpoint=server.endpoint, seed=1)
    env.reset()
    pool = env._pool
    half = env.no_action(4)
    for ids in ([0, 1, 2, 3], (0, 1, 2, 3), np.arange(4), [4, 5, 6, 7]):
        *_, info = env.step(half, env_ids=ids)
        assert list(info["env_ids"]) == list(ids) and not info["env_ids"].flags.writeable
    assert len(pool._subset_encoders) == 2  # list, tuple and int64 array share a key
    with pytest.raises(ValueError):
        env.step(half, env_ids=[0, 1, 2, -1])
    with pytest.raises(atcsim.AtcsimError, match=r"env_ids\[3\]=8"):
        env.step(half, env_ids=[0, 1, 2, 8])
    with pytest.raises(atcsim.AtcsimError, match=r"env_ids\[3\].*appears twice"):
        env.step(half, env_ids=[0, 1, 2, 2])
    with pytest.raises(atcsim.AtcsimError, match=r"actions.shape=\[3,4,2\]"):
        env.step(env.no_action(3), env_ids=[0, 1, 2, 3])
    # 28 pairs and 56 triples: more subsets than the cache holds.
    for ids in itertools.chain(*(itertools.combinations(range(8), n) for n in (2, 3))):
        env.step(env.no_action(len(ids)), env_ids=ids)
    assert 0 < len(pool._subset_encoders) <= 64
    *_, info = env.step(half, env_ids=[7, 6, 5, 4])
    assert list(info["env_ids"]) == [7, 6, 5, 4]
    env.close()


def test_subset_steps_spliced_equal_the_message_path(server):
    """Two pools of the same seed step the same subsets with the same actions, one spliced and
    one through protobuf messages: every output is the same."""
    envs = [atcsim.vector_env({"env": "PA", "num_aircraft": 6}, 6, endpoint=server.endpoint,
                              seed=4) for _ in range(2)]
    envs[1]._pool._encoder_for = lambda env_ids: (None, None)  # the message path only
    for env in envs:
        env.reset()
    rng = np.random.default_rng(5)
    for _ in range(150):
        ids = rng.choice(6, size=3, replace=False)
        actions = rng.uniform(-1, 1, (3, 6, 1)).astype(np.float32)
        out = [env.step(actions, env_ids=ids.tolist()) for env in envs]
        for a, b in zip(out[0][:4], out[1][:4]):
            assert np.array_equal(a, b)
        assert out[0][4]["episodes"] == out[1][4]["episodes"]
    assert envs[0]._pool._subset_encoders and not envs[1]._pool._subset_encoders
    for env in envs:
        env.close()


def test_varint_is_protobufs():
    for value in (0, 1, 127, 128, 255, 300, 2**21, 2**63, 2**64 - 1):
        wire = pb.Request(request_id=value).SerializeToString()
        assert wire == (b"\x10" + varint(value) if value else b"")


def test_fast_path_steps_still_get_the_servers_errors(server):
    """Full-batch steps are spliced; a wrong shape takes the message path so the server can name
    it, and bad values sent spliced are refused like any others, leaving the env stepping."""
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 5}, 2, endpoint=server.endpoint, seed=3)
    env.reset()
    with pytest.raises(atcsim.AtcsimError, match=r"actions.shape=\[2,5,1\]"):
        env.step(np.zeros((2, 5, 1), np.float32))
    bad = np.zeros((2, 5, 2), np.float32)
    bad[1, 3, 0] = np.nan
    with pytest.raises(atcsim.AtcsimError, match="nan"):
        env.step(bad)
    obs, *_ = env.step(np.zeros((2, 5, 2), np.float64))  # converted, then spliced
    assert obs.shape == (2, 5, 36)
    env.close()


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

"""The connection layer: the spliced step encoding is protobuf's bytes, and errors still name
what was wrong when steps take the fast path."""

import numpy as np
import pytest

import atcsim
from atcsim._proto import pb
from atcsim.connection import PROTOCOL_VERSION, StepEncoder, varint


def message_bytes(pool_id, request_id, actions):
    request = pb.Request(protocol_version=PROTOCOL_VERSION, request_id=request_id)
    request.step.pool_id = pool_id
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

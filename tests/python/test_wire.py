"""atcsim._wire, the compiled decoder of packed replies: it gives the arrays protobuf gives for
every reply it takes, declines every other without losing it, and the pools use it."""

import numpy as np
import pytest
import zmq

import atcsim
from atcsim import remote_pool
from atcsim._proto import pb
from atcsim.connection import Connection
from atcsim.errors import AtcsimError
from atcsim.remote_pool import Batch, RemotePool

FIELDS = ("obs", "reward", "terminated", "truncated", "active", "present", "autoreset", "state")
_wire = remote_pool._wire


def test_the_extension_is_built():
    # scripts/setup.sh installs client_py with a compiler at hand, so a missing module here is a
    # broken build, not the fallback a user without a compiler gets.
    assert _wire is not None, "atcsim._wire was not compiled (pip install -e client_py)"
    assert remote_pool.COMPILED_DECODE


def raw_replies(pool, conn, requests):
    """Each request's reply as the frame the decoders read, received the way protocol tests
    receive (Connection.recv_raw) and encoded again, with the env ids the request named. A
    request is its id (the whole pool) or (id, env ids)."""
    out = []
    for request in requests:
        request_id, env_ids = request if isinstance(request, tuple) else (request, None)
        response = conn.recv_raw()
        assert response.request_id == request_id
        ids = np.arange(pool.num_envs) if env_ids is None else np.array(env_ids, np.int64)
        out.append((request_id, ids, zmq.Frame(response.SerializeToString())))
    return out


def protobuf_batch(pool, frame, ids):
    response = pb.Response.FromString(frame.bytes)
    return pool.decode(getattr(response, response.WhichOneof("body")), ids, ())


@pytest.mark.parametrize("with_state", [False, True])
def test_every_reply_it_takes_decodes_as_protobuf_does(server, with_state):
    """Resets, full and partial steps, through episode ends: the compiled arrays equal the
    protobuf path's bit for bit, with its dtypes, shapes and flags, and so do the episode
    metrics, value for value and type for type."""
    conn = Connection(server.endpoint, timeout_s=30)
    pool = RemotePool(conn, {"env": "PA", "num_aircraft": 5}, 4, base_seed=3,
                      with_state=with_state, shared_memory=False)
    rng = np.random.default_rng(8)
    requests = [pool.reset_async()]
    for k in range(1500):
        ids = None if k % 4 else [3, 1]
        actions = rng.uniform(-1, 1, (4 if ids is None else 2, 5, 1)).astype(np.float32)
        requests.append((pool.step_async(actions, ids), ids))
    with_episodes = 0
    for request_id, ids, frame in raw_replies(pool, conn, requests):
        want = protobuf_batch(pool, frame, ids)
        got = pool._packed_reply(len(ids))(frame, request_id)
        assert got is not None and len(got) == (9 if with_state else 8)
        assert got[-1] == want.episodes
        for dict_got, dict_want in zip(got[-1], want.episodes):
            assert list(dict_got) == list(dict_want)
            assert [type(v) for v in dict_got.values()] == [type(v) for v in dict_want.values()]
        with_episodes += len(want.episodes) > 0
        for name, array in zip(FIELDS, got[:-1]):
            other = getattr(want, name)
            assert array.dtype == other.dtype and array.shape == other.shape, name
            assert array.tobytes() == other.tobytes(), name
            assert array.flags.aligned and array.flags.c_contiguous, name
            assert not array.flags.writeable and not array.flags.owndata, name
    assert with_episodes > 5
    pool.close()
    conn.close()


def test_it_declines_what_only_protobuf_handles(server):
    """Another request's reply, an error, a shared-memory slot, a blob of another size: None,
    and the message is left as it was."""
    conn = Connection(server.endpoint, timeout_s=30)
    pool = RemotePool(conn, {"env": "SA", "num_aircraft": 6}, 2, base_seed=1,
                      shared_memory=False)
    request_id = pool.reset_async()
    [(_, ids, frame)] = raw_replies(pool, conn, [request_id])
    decoder = pool._packed_reply(2)
    assert decoder(frame, request_id) is not None
    assert decoder(frame, request_id + 1) is None
    assert decoder(bytes(frame.bytes), request_id) is not None  # any buffer
    other_size = remote_pool._wire.PackedReply(pool._packed_layout(2).size + 16,
                                               pool._packed_layout(2).fields)
    assert other_size(frame, request_id) is None
    reply = pb.Response.FromString(frame.bytes)
    with_slot = pb.Response()
    with_slot.CopyFrom(reply)
    with_slot.reset.shared_slot = 0
    assert decoder(with_slot.SerializeToString(), request_id) is None
    failed = pb.Response()
    failed.CopyFrom(reply)
    failed.status.code = pb.INVALID_ARGUMENT
    assert decoder(failed.SerializeToString(), request_id) is None
    worded = pb.Response()
    worded.CopyFrom(reply)
    worded.status.message = "OK, but with words"
    assert decoder(worded.SerializeToString(), request_id) is None
    twice = pb.Response()  # two bodies: protobuf merges them, episode metrics and all
    twice.CopyFrom(reply)
    twice.reset.episodes.add(env_id=0)
    assert decoder(frame.bytes + twice.SerializeToString(),
                   request_id) is None
    hello = pb.Response(request_id=request_id)
    hello.hello.protocol_version = 1
    assert decoder(hello.SerializeToString(), request_id) is None
    # The real error reply to a bad step.
    bad = pool.step_async(np.zeros((2, 6, 9), np.float32))
    [(_, _, error_frame)] = raw_replies(pool, conn, [bad])
    assert pb.Response.FromString(error_frame.bytes).status.code != pb.OK
    assert decoder(error_frame, bad) is None
    pool.close()
    conn.close()


def test_damaged_bytes_are_declined_or_read_as_protobuf_reads_them(server):
    """Every prefix of two replies (a reset's, and a step's with episode metrics) and 3 000 of
    each with a byte or two changed, half of them before the blob, where the header and the
    metrics lie: where the decoder returns anything, protobuf parses the bytes as the same OK
    reply to this request, with that blob and those metrics."""
    conn = Connection(server.endpoint, timeout_s=30)
    pool = RemotePool(conn, {"env": "PA", "num_aircraft": 3}, 1, base_seed=2,
                      shared_memory=False)
    request_id = pool.reset_async()
    replies = [raw_replies(pool, conn, [request_id])[0]]
    while len(replies) < 2:
        request_id = pool.step_async(np.ones((1, 3, 1), np.float32))
        reply = raw_replies(pool, conn, [request_id])[0]
        if pb.Response.FromString(reply[2].bytes).step.episodes:
            replies.append(reply)
    decoder = pool._packed_reply(1)
    rng = np.random.default_rng(0)
    accepted = with_metrics = 0
    for request_id, _, frame in replies:
        good = bytes(frame.bytes)
        blob_at = good.find(getattr(pb.Response.FromString(good),
                                    "reset" if request_id == replies[0][0] else "step").packed)
        damaged = [good[:n] for n in range(len(good))]
        for k in range(3000):
            b = bytearray(good)
            for _ in range(rng.integers(1, 3)):
                b[rng.integers(blob_at if k % 2 else len(b))] = rng.integers(256)
            damaged.append(bytes(b))
        for data in damaged:
            got = decoder(data, request_id)
            if got is None:
                continue
            accepted += 1
            reply = pb.Response.FromString(data)  # must parse: the decoder read it well formed
            assert reply.request_id == request_id and reply.status.code == pb.OK
            batch = getattr(reply, reply.WhichOneof("body"))
            assert not batch.HasField("shared_slot")
            assert got[0].base == batch.packed
            want = [remote_pool.metrics_to_dict(m) for m in batch.episodes]
            assert repr(got[-1]) == repr(want)  # NaN-safe, and exact for floats
            assert [[type(v) for v in d.values()] for d in got[-1]] == [
                [type(v) for v in d.values()] for d in want]
            with_metrics += len(want) > 0
    assert accepted > 2000 and with_metrics > 500
    pool.close()
    conn.close()


def test_bad_fields_are_refused_by_name():
    with pytest.raises(ValueError, match="fit in the 8 byte blob"):
        remote_pool._wire.PackedReply(8, [(0, np.float32, (3,))])
    with pytest.raises(ValueError, match="1 to 8 of them"):
        remote_pool._wire.PackedReply(8, [])
    with pytest.raises(ValueError, match="a plain dtype"):
        remote_pool._wire.PackedReply(64, [(0, np.dtype([("a", "<f4")]), (2,))])
    with pytest.raises(TypeError):
        remote_pool._wire.PackedReply(8, [(0, "not a dtype at all", (1,))])
    decoder = remote_pool._wire.PackedReply(8, [(0, np.float32, (2,))])
    with pytest.raises(TypeError, match="no keywords"):
        decoder(b"", 1, extra=1)
    with pytest.raises(TypeError):
        decoder("a str is no buffer", 1)


def test_the_arrays_outlive_the_frame(server):
    conn = Connection(server.endpoint, timeout_s=30)
    pool = RemotePool(conn, {"env": "SA", "num_aircraft": 4}, 1, base_seed=2,
                      shared_memory=False)
    request_id = pool.reset_async()
    [(_, _, frame)] = raw_replies(pool, conn, [request_id])
    want = pb.Response.FromString(frame.bytes).reset.packed
    got = pool._packed_reply(1)(frame, request_id)
    del frame
    assert got[0].base is got[1].base and isinstance(got[0].base, bytes)
    assert got[0].base == want
    pool.close()
    conn.close()


def test_pools_take_the_compiled_path_and_see_what_protobuf_sees(server, monkeypatch):
    """Two envs of the same seeds, one decoding with atcsim._wire and one with protobuf alone:
    the same batches step for step, episode metrics included, and the compiled one decoded most
    replies itself; pipelined requests waited out of order lose nothing."""
    config = {"env": "PA", "num_aircraft": 5}
    compiled = atcsim.vector_env(config, 2, endpoint=server.endpoint, seed=4)
    monkeypatch.setattr(remote_pool, "COMPILED_DECODE", False)
    plain = atcsim.vector_env(config, 2, endpoint=server.endpoint, seed=4)
    assert compiled._pool._packed_replies is not None and plain._pool._packed_replies is None
    taken = []
    connection = compiled._connection
    waited, round_trip = connection.recv_packed, connection.round_trip_packed

    def counting_wait(*args):  # pipelined steps
        arrays = waited(*args)
        taken.append(arrays is not None)
        return arrays

    def counting_round_trip(*args):  # whole-pool steps (None: actions it does not send)
        sent = round_trip(*args)
        if sent is not None:
            taken.append(sent[1] is not None)
        return sent

    connection.recv_packed, connection.round_trip_packed = counting_wait, counting_round_trip
    compiled.reset()
    plain.reset()
    rng = np.random.default_rng(5)
    episodes = 0
    for k in range(400):
        actions = rng.uniform(-1, 1, compiled.action_space.shape).astype(np.float32)
        if k % 10 == 0:  # two halves in flight, the second waited first
            both = [env.step_async(actions[:1], [0]) for env in (compiled, plain)]
            later = [env.step_async(actions[1:], [1]) for env in (compiled, plain)]
            for env, handle in zip((compiled, plain), later):
                env.step_wait(handle)
            results = [env.step_wait(handle) for env, handle in zip((compiled, plain), both)]
        else:
            results = [env.step(actions) for env in (compiled, plain)]
        (ca, *_, cinfo), (pa, *_, pinfo) = results
        for got, want in zip(results[0][:4], results[1][:4]):
            assert got.dtype == want.dtype and np.array_equal(got, want)
        for name in ("active", "present", "autoreset", "env_ids"):
            assert np.array_equal(cinfo[name], pinfo[name]), name
        assert cinfo["episodes"] == pinfo["episodes"]
        episodes += len(cinfo["episodes"])
    assert episodes > 0
    # Every whole-pool step, episode ends included; a pipelined wait whose reply came while
    # another was awaited finds it kept, which the protobuf path then reads.
    assert sum(taken) >= 360 and not all(taken)
    with pytest.raises(AtcsimError, match="actions"):  # an error still raises, named
        compiled.step(np.zeros((2, 5, 9), np.float32))
    compiled.close()
    plain.close()


def test_a_step_that_times_out_leaves_the_next_one_its_own_reply(server):
    """The one-call whole-pool step waits with the connection's timeout like any receive; the
    late reply, when it comes, is kept apart and the next step gets its own."""
    import os
    import signal

    from atcsim.errors import AtcsimTimeout

    env = atcsim.vector_env({"env": "SA", "num_aircraft": 4}, 1, endpoint=server.endpoint,
                            seed=3, timeout_s=30)
    twin = atcsim.vector_env({"env": "SA", "num_aircraft": 4}, 1, endpoint=server.endpoint,
                             seed=3)
    env.reset()
    twin.reset()
    assert env._pool._whole_step_decoder is not None
    actions = env.no_action()
    for _ in range(3):  # the default timeout, then one set on the fly, on the fast path
        env.step(actions)
        twin.step(actions)
    env._connection.timeout_s = 0.2
    os.kill(server.process.pid, signal.SIGSTOP)
    try:
        with pytest.raises(AtcsimTimeout, match="within 0.2 s"):
            env.step(actions)
    finally:
        os.kill(server.process.pid, signal.SIGCONT)
    twin.step(actions)  # the step that timed out happened on the server all the same
    got, want = env.step(actions), twin.step(actions)
    for a, b in zip(got[:4], want[:4]):
        assert np.array_equal(a, b)
    env.close()
    twin.close()


def test_splice_writes_what_the_step_encoder_writes():
    from atcsim.connection import StepEncoder

    encoder = StepEncoder(7, (2, 3, 2))
    actions = np.arange(12, dtype=np.float32).reshape(2, 3, 2)
    for request_id in (0, 1, 127, 128, 300, 1 << 35, (1 << 64) - 1):
        want = encoder.encode(request_id, actions.tobytes())
        assert _wire.splice(encoder._version, request_id, encoder._body, actions) == want
        assert _wire.splice(encoder._version, request_id, encoder._body,
                            actions.tobytes()) == want
        parsed = pb.Request.FromString(want)
        assert parsed.request_id == request_id and parsed.step.pool_id == 7
    with pytest.raises(ValueError, match="not C-contiguous"):  # a strided view
        _wire.splice(encoder._version, 1, encoder._body, actions[:, ::2])
    with pytest.raises(OverflowError):
        _wire.splice(encoder._version, -1, encoder._body, actions)


def test_splice_with_a_shape_takes_only_the_actions_the_fast_path_sends():
    from atcsim.connection import StepEncoder

    class Subclass(np.ndarray):
        pass

    encoder = StepEncoder(7, (2, 3, 2))
    actions = np.arange(12, dtype=np.float32).reshape(2, 3, 2)
    assert (_wire.splice(encoder._version, 5, encoder._body, actions, encoder.shape) ==
            encoder.encode(5, actions.tobytes()))
    for other in (actions.astype(np.float64), actions.astype(">f4"), actions.reshape(3, 2, 2),
                  actions.reshape(2, 6), np.zeros((2, 3, 4), np.float32)[:, :, ::2],
                  actions.view(Subclass), actions.tolist(), actions.tobytes()):
        assert _wire.splice(encoder._version, 5, encoder._body, other, encoder.shape) is None
    huge = (2, 3, 1 << 70)  # a dim past any array's is no match, not an error
    assert _wire.splice(encoder._version, 5, encoder._body, actions, huge) is None


@pytest.mark.parametrize("with_state", [False, True])
def test_the_whole_pool_decoder_makes_the_batch_the_tuple_makes(server, with_state):
    """The whole-pool step's decoder builds the Batch itself (batch=): the same fields as the
    Batch made from the tuple decoder of the same reply, through episode ends."""
    import dataclasses

    conn = Connection(server.endpoint, timeout_s=30)
    pool = RemotePool(conn, {"env": "PA", "num_aircraft": 3, "max_time_s": 600}, 2, base_seed=5,
                      with_state=with_state, shared_memory=False)
    assert not hasattr(remote_pool.Batch, "__post_init__")  # what batch= would skip
    rng = np.random.default_rng(1)
    requests = [pool.reset_async()] + [
        pool.step_async(rng.uniform(-1, 1, (2, 3, 1)).astype(np.float32)) for _ in range(300)]
    episodes = 0
    for request_id, ids, frame in raw_replies(pool, conn, requests):
        got = pool._whole_step_decoder(frame, request_id)
        arrays = pool._packed_reply(2)(frame, request_id)
        want = remote_pool.Batch(ids, *arrays[:7], arrays[-1],
                                 arrays[7] if with_state else None)
        assert type(got) is remote_pool.Batch
        for field in dataclasses.fields(remote_pool.Batch):
            a, b = getattr(got, field.name), getattr(want, field.name)
            if isinstance(b, np.ndarray):
                assert a.dtype == b.dtype and a.shape == b.shape, field.name
                assert a.tobytes() == b.tobytes(), field.name
            else:
                assert a == b, field.name
        assert got.env_ids is pool._all_ids
        episodes += len(got.episodes)
    assert episodes > 0
    pool.close()
    conn.close()


def test_bad_batch_arguments_are_refused_by_name():
    fields = [(0, np.float32, (2,))]

    class WithNew:
        def __new__(cls):
            return super().__new__(cls)

    class Plain:
        pass

    with pytest.raises(ValueError, match="must not define __new__"):
        remote_pool._wire.PackedReply(8, fields, batch=(WithNew, ("a", "b"), ()))
    with pytest.raises(ValueError, match="2 names"):
        remote_pool._wire.PackedReply(8, fields, batch=(Plain, ("a",), ()))
    with pytest.raises(TypeError, match="names must be strings"):
        remote_pool._wire.PackedReply(8, fields, batch=(Plain, ("a", 1), ()))
    with pytest.raises(TypeError, match="constants must be"):
        remote_pool._wire.PackedReply(8, fields, batch=(Plain, ("a", "b"), (("c",),)))
    with pytest.raises(TypeError):
        remote_pool._wire.PackedReply(8, fields, batch=(len, ("a", "b"), ()))
    with pytest.raises(TypeError):  # keyword only
        remote_pool._wire.PackedReply(8, fields, (Plain, ("a", "b"), ()))
    made = remote_pool._wire.PackedReply(8, fields, batch=(Plain, ("a", "b"), (("c", 3),)))
    assert made is not None


def test_strided_and_other_actions_take_the_general_path(server):
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 4}, 2, endpoint=server.endpoint,
                            seed=3)
    twin = atcsim.vector_env({"env": "SA", "num_aircraft": 4}, 2, endpoint=server.endpoint,
                             seed=3)
    env.reset()
    twin.reset()
    rng = np.random.default_rng(2)
    for k in range(20):
        actions = rng.uniform(-1, 1, (2, 4, 4)).astype(np.float32)
        given = [actions[:, :, ::2], actions[:, :, ::2].astype(np.float64),
                 actions[:, :, ::2].tolist()][k % 3]
        got, want = env.step(given), twin.step(np.ascontiguousarray(actions[:, :, ::2]))
        for a, b in zip(got[:4], want[:4]):
            assert np.array_equal(a, b)
    env.close()
    twin.close()


def test_a_blob_in_a_frame_of_its_own_is_left_to_protobuf(server):
    """16 envs of 20 aircraft make a blob over 32 KiB, which the server sends in a frame after
    the message: the pool makes no decoder for it, and a half batch, inside the message, gets
    one; both step as the protobuf path does."""
    conn = Connection(server.endpoint, timeout_s=30)
    pool = RemotePool(conn, {"env": "SA", "num_aircraft": 20}, 16, base_seed=1,
                      shared_memory=False)
    assert pool._packed_layout(16).size >= remote_pool.TENSOR_FRAME_MIN_BYTES
    assert pool._packed_layout(8).size < remote_pool.TENSOR_FRAME_MIN_BYTES
    assert pool._whole_step_decoder is None and pool._packed_reply(16) is None
    assert pool._packed_reply(8) is not None
    pool.reset()
    request_id = pool.step_async(np.zeros((16, 20, 2), np.float32))
    body, frames = conn.recv_with_frames(request_id)
    assert not body.packed and len(frames) == 1  # the blob follows the message
    assert len(frames[0]) == pool._packed_layout(16).size
    full = pool.step(np.zeros((16, 20, 2), np.float32))
    half = pool.step(np.zeros((8, 20, 2), np.float32), list(range(8)))
    assert full.obs.shape == (16, 20, 36) and half.obs.shape == (8, 20, 36)
    pool.close()
    conn.close()


def test_metrics_at_the_edges_of_their_types_read_as_protobuf_reads_them(server):
    """Episode metrics written by hand: every field at an extreme of its type, the repeated one
    both packed and not, an unknown field and a known one of another wire type (which protobuf
    ignores), a scalar given twice (the last wins)."""
    from atcsim.connection import varint

    conn = Connection(server.endpoint, timeout_s=30)
    pool = RemotePool(conn, {"env": "SA", "num_aircraft": 4}, 1, base_seed=2,
                      shared_memory=False)
    request_id = pool.reset_async()
    [(_, _, frame)] = raw_replies(pool, conn, [request_id])
    reply = pb.Response.FromString(frame.bytes)
    metrics = pb.EpisodeMetrics(
        env_id=(1 << 32) - 1, seed=(1 << 64) - 1, num_aircraft=-(1 << 31), intrusions=-5,
        actions=1 << 40, actions_per_aircraft=[-1, 0, (1 << 31) - 1], distance_overhead=-0.0,
        steps=(1 << 31) - 1, aircraft_exited=-7, episode_return=float("-inf"), terminated=True,
        truncated=False, closed_by_autoreset=True).SerializeToString()
    metrics += (varint(6 << 3) + varint(42)                     # the repeated field, unpacked
                + varint(99 << 3 | 2) + varint(3) + b"abc"      # an unknown field
                + varint(3 << 3 | 5) + b"\x01\x02\x03\x04"      # num_aircraft as fixed32
                + varint(4 << 3) + varint(9)                    # intrusions again: 9 wins
                + varint(7 << 3) + varint(1)                    # a double as a varint
                + varint(11 << 3) + varint(2))                  # a bool written as 2
    batch = reply.reset.SerializeToString() + varint(8 << 3 | 2) + varint(len(metrics)) + metrics
    head = pb.Response(request_id=request_id)
    head.status.SetInParent()
    data = (head.SerializeToString() + varint(12 << 3 | 2) + varint(len(batch)) + batch)
    want = [remote_pool.metrics_to_dict(m)
            for m in pb.Response.FromString(data).reset.episodes]
    assert want[0]["intrusions"] == 9 and want[0]["actions_per_aircraft"][-1] == 42
    got = pool._packed_reply(1)(data, request_id)
    assert got is not None
    assert repr(got[-1]) == repr(want)
    assert [type(v) for v in got[-1][0].values()] == [type(v) for v in want[0].values()]
    pool.close()
    conn.close()

"""Every kind of bad input over the real socket: an error naming what was wrong, no state change,
and a good request that still works afterwards."""

import re
import time

import numpy as np
import pytest
import zmq

import atcsim
from atcsim._proto import pb
from atcsim.compliance import send_step  # the suite's: a step whatever is wrong with it
from atcsim.connection import PROTOCOL_VERSION, Connection


@pytest.fixture
def small_server(server_factory):
    return server_factory(extra_args=["--max-envs-per-pool", "8", "--max-aircraft", "50",
                                      "--max-request-bytes", "65536"])


@pytest.fixture
def conn(small_server):
    c = Connection(small_server.endpoint, timeout_s=10)
    yield c
    c.close()


def make_pool(conn, env="SA", aircraft=5, envs=2):
    made = conn.call("make", pb.MakeRequest(config=pb.EnvConfig(env=env, num_aircraft=aircraft),
                                            num_envs=envs, base_seed=1))
    conn.call("reset", pb.ResetRequest(pool_id=made.pool_id))
    return made.pool_id


def step(conn, pool_id, actions, env_ids=()):
    """A step of ``actions`` as float32, whatever is wrong with it; its (batch, blob)."""
    return conn.recv_with_blob(send_step(conn, pool_id, actions, env_ids))


def call_step(conn, pool_id, actions, env_ids=()):
    return step(conn, pool_id, actions, env_ids)[0]


def still_works(conn, pool_id, steps_before):
    """A good step succeeds and the pool's env step count moved by exactly one."""
    out, blob = step(conn, pool_id, np.full((2, 5, 2), -1, np.float32))
    assert out.num_envs == 2 and len(blob) > 2 * 5 * 36 * 4
    stats = conn.call("stats", pb.StatsRequest())
    assert stats.env_steps == steps_before + 2


def raw_response(conn, payload):
    conn.send_raw(payload)
    return conn.recv_raw()


def expect_error(fn, code, fragment, field=None):
    """``fn`` raises ``code`` with ``fragment`` in its message, and, given ``field``, names that
    field in the status (AtcsimError.field)."""
    with pytest.raises(atcsim.AtcsimError) as err:
        fn()
    assert err.value.code == code
    assert fragment in err.value.message, err.value.message
    if field is not None:
        assert err.value.field == field, err.value.field


def test_garbage_bytes(conn):
    pool = make_pool(conn)
    resp = raw_response(conn, b"\xff\xfe garbage \x00\x01")
    assert resp.status.code == pb.PROTOCOL
    still_works(conn, pool, 0)


def test_unknown_message_and_missing_body(conn):
    pool = make_pool(conn)
    # Field 99 is unknown to v2; the envelope then has no body.
    resp = raw_response(conn, bytes([0x08, PROTOCOL_VERSION, 0x10, 0x05]) + b"\x9a\x06\x02hi")
    assert resp.status.code == pb.PROTOCOL and "no body" in resp.status.message
    assert resp.request_id == 5
    still_works(conn, pool, 0)


def test_wrong_protocol_version(conn):
    pool = make_pool(conn)
    req = pb.Request(protocol_version=PROTOCOL_VERSION + 1, request_id=3)
    req.stats.SetInParent()
    resp = raw_response(conn, req.SerializeToString())
    assert resp.status.code == pb.PROTOCOL
    assert f"protocol_version={PROTOCOL_VERSION + 1}" in resp.status.message
    assert resp.status.field == "protocol_version"
    still_works(conn, pool, 0)


def test_unknown_pool_and_env_ids(conn):
    pool = make_pool(conn)
    expect_error(lambda: conn.call("reset", pb.ResetRequest(pool_id=12345)), "NOT_FOUND",
                 "pool_id=12345", field="pool_id")
    expect_error(lambda: call_step(conn, pool, np.zeros((1, 5, 2)), [7]),
                 "NOT_FOUND", "env_ids[0]=7", field="env_ids[0]")
    expect_error(lambda: call_step(conn, pool, np.zeros((2, 5, 2)), [1, 1]),
                 "INVALID_ARGUMENT", "twice", field="env_ids[1]")
    still_works(conn, pool, 0)


def test_bad_resets(conn):
    pool, twin = make_pool(conn), make_pool(conn)  # the same seed: the same scenarios
    for reset, code, fragment, field in [
            (dict(seeds=[1]), "INVALID_ARGUMENT", "seeds.size=1", "seeds.size"),
            (dict(seeds=[1, 2], scenario_set="test", scenario_indices=[0, 1]), "INVALID_ARGUMENT",
             "not both", "seeds"),
            (dict(scenario_indices=[0, 1]), "INVALID_ARGUMENT", "scenario_set",
             "scenario_indices"),
            (dict(scenario_set="holdout", scenario_indices=[0, 1]), "INVALID_ARGUMENT",
             "scenario_set=holdout", "scenario_set"),
            (dict(scenario_set="test", scenario_indices=[0]), "INVALID_ARGUMENT",
             "scenario_indices.size=1", "scenario_indices.size"),
            (dict(scenario_set="test", scenario_indices=[0, 10**9]), "INVALID_ARGUMENT",
             "scenario_indices[1]", "scenario_indices[1]"),
            (dict(env_ids=[0, 2]), "NOT_FOUND", "env_ids[1]=2", "env_ids[1]")]:
        expect_error(lambda: conn.call("reset", pb.ResetRequest(pool_id=pool, **reset)), code,
                     fragment, field=field)
    # None of them reset anything: the pool steps on exactly as its untouched twin does.
    actions = np.full((2, 5, 2), 0.5, np.float32)
    for _ in range(3):
        assert step(conn, pool, actions)[1].bytes == step(conn, twin, actions)[1].bytes
    still_works(conn, pool, 12)


def test_actions_of_the_wrong_size(conn):
    pool = make_pool(conn)
    expect_error(lambda: call_step(conn, pool, np.zeros((2, 5, 1))), "INVALID_ARGUMENT",
                 "actions=40 bytes: must be 2 envs x 5 agents x 2 x 4 bytes (float32) = 80",
                 field="actions")
    doubles = np.zeros((2, 5, 2)).view(np.float32)  # float64 actions: twice the bytes
    expect_error(lambda: call_step(conn, pool, doubles), "INVALID_ARGUMENT", "actions=160 bytes",
                 field="actions")
    expect_error(lambda: call_step(conn, pool, np.zeros(19)), "INVALID_ARGUMENT",
                 "actions=76 bytes", field="actions")
    still_works(conn, pool, 0)


@pytest.mark.parametrize("value,fragment", [(np.nan, "nan"), (np.inf, "inf"), (1.5, "1.5"),
                                            (-2.0, "-2")])
def test_bad_action_values(conn, value, fragment):
    pool = make_pool(conn)
    a = np.full((2, 5, 2), -1, np.float32)
    a[1, 3, 1] = value
    # Row 1 of the batch's actions, agent 3, its second action (turn).
    expect_error(lambda: call_step(conn, pool, a), "INVALID_ARGUMENT",
                 "actions[1][3].turn=" + fragment, field="actions[1][3].turn")
    still_works(conn, pool, 0)


def test_request_over_the_size_limit(conn):
    pool = make_pool(conn)
    resp = raw_response(conn, b"\x00" * 70000)
    assert resp.status.code == pb.RESOURCE_EXHAUSTED and "over the limit" in resp.status.message
    still_works(conn, pool, 0)


def test_over_the_caps(conn):
    pool = make_pool(conn)
    expect_error(lambda: conn.call("make", pb.MakeRequest(
        config=pb.EnvConfig(env="SA", num_aircraft=5), num_envs=9)), "RESOURCE_EXHAUSTED",
        "num_envs=9", field="make.num_envs")
    expect_error(lambda: conn.call("make", pb.MakeRequest(
        config=pb.EnvConfig(env="SA", num_aircraft=60), num_envs=1)), "RESOURCE_EXHAUSTED",
        "num_aircraft=60", field="scenario.num_aircraft")
    still_works(conn, pool, 0)


def test_invalid_configs(conn):
    pool = make_pool(conn)
    # A config parameter's error names it as EnvSpec.resolved_params does, however it was given.
    cases = [(pb.EnvConfig(env="XX"), "NOT_FOUND", "XX", "env"),
             (pb.EnvConfig(env="SA", num_aircraft=1), "INVALID_ARGUMENT", "num_aircraft=1",
              "scenario.num_aircraft"),
             (pb.EnvConfig(env="SA", params={"scenario.num_aircraft": 20}), "INVALID_ARGUMENT",
              "set it with the config's num_aircraft", "params.scenario.num_aircraft"),
             (pb.EnvConfig(env="SA", num_neighbours=0), "INVALID_ARGUMENT", "num_neighbours=0",
              "num_neighbours"),
             (pb.EnvConfig(env="SA", termination="maybe"), "INVALID_ARGUMENT", "maybe",
              "termination"),
             (pb.EnvConfig(env="SA", params={"reward.drift": float("nan")}), "INVALID_ARGUMENT",
              "reward.drift=nan", "reward.drift"),
             (pb.EnvConfig(env="SA", params={"warp_speed": 9}), "NOT_FOUND", "warp_speed",
              "params.warp_speed"),
             (pb.EnvConfig(env="SA", num_aircraft=20,
                          params={"scenario.min_start_separation_nm": 30}),
              "UNAVAILABLE", "could not place", "scenario.num_aircraft")]
    for config, code, fragment, field in cases:
        expect_error(lambda: conn.call("make", pb.MakeRequest(config=config, num_envs=1)), code,
                     fragment, field=field)
    stats = conn.call("stats", pb.StatsRequest())
    assert stats.pools == 1
    still_works(conn, pool, 0)


def test_step_before_reset(conn):
    made = conn.call("make", pb.MakeRequest(config=pb.EnvConfig(env="SA", num_aircraft=5),
                                            num_envs=2))
    expect_error(lambda: call_step(conn, made.pool_id, np.zeros((2, 5, 2))),
                 "FAILED_PRECONDITION", "has not been reset", field="")
    expect_error(lambda: call_step(conn, made.pool_id, np.zeros((1, 5, 2)), [1]),
                 "FAILED_PRECONDITION", "env 1 has not been reset", field="env_ids[0]")


def test_a_multipart_message_gets_an_error_and_other_clients_are_unaffected(small_server):
    ctx = zmq.Context.instance()
    rogue = ctx.socket(zmq.DEALER)
    rogue.connect(small_server.endpoint)
    rogue.send_multipart([b"one", b"two", b"three"])
    assert rogue.poll(5000)
    resp = pb.Response()
    resp.ParseFromString(rogue.recv())
    assert resp.status.code == pb.PROTOCOL
    rogue.close(0)
    with Connection(small_server.endpoint) as good:
        assert good.call("hello", pb.HelloRequest()).protocol_version == PROTOCOL_VERSION


def suppressed_count(line):
    """N of the server's "N log line(s) suppressed" summary line, or None for another line."""
    match = re.match(r"atcsim-server: (\d+) log line\(s\) suppressed", line)
    return int(match.group(1)) if match else None


def test_a_client_flooding_bad_input_gets_every_error_but_the_log_stays_bounded(server_factory):
    """Every refused request is answered, but its log lines (the server's own for a multipart
    message, protobuf's for a string of invalid UTF-8) stay within --log-lines-per-s after the
    burst, and the summaries account for every line left out."""
    server = server_factory(extra_args=["--log-lines-per-s", "5", "--log-burst", "10"])
    rogue = zmq.Context.instance().socket(zmq.DEALER)
    rogue.connect(server.endpoint)
    hello = bytes([0x0A, 2, 0xFF, 0xFE])  # HelloRequest.client_name: not UTF-8
    not_utf8 = bytes([0x08, PROTOCOL_VERSION, 0x10, 7, 0x52, len(hello)]) + hello
    floods = 0
    start = time.monotonic()
    for k in range(1200):
        if k % 6:
            rogue.send(not_utf8)
        else:
            rogue.send_multipart([b"one", b"two", b"three"])
        assert rogue.poll(5000)
        resp = pb.Response()
        resp.ParseFromString(rogue.recv())
        assert resp.status.code == pb.PROTOCOL
        floods += 1
    rogue.close(0)

    def counts():
        lines = [line.rstrip("\n") for line in list(server.stderr_lines)]
        summaries = [suppressed_count(line) for line in lines]
        logged = sum(n is None for n in summaries)
        return lines, logged, sum(n for n in summaries if n is not None)

    # The summary of the flood's tail comes within a token's time (0.2 s) of its end.
    deadline = time.monotonic() + 10
    lines, logged, suppressed = counts()
    while logged + suppressed < floods and time.monotonic() < deadline:
        time.sleep(0.05)
        lines, logged, suppressed = counts()
    elapsed = time.monotonic() - start
    assert logged + suppressed == floods, lines
    assert suppressed > 0
    assert len(lines) <= 10 + 5 * elapsed + 1, (len(lines), elapsed)
    assert any("invalid UTF-8" in line and "protobuf" in line for line in lines)
    assert any("expected 1 or 2; refused" in line for line in lines)
    with Connection(server.endpoint) as good:
        assert good.call("hello", pb.HelloRequest()).protocol_version == PROTOCOL_VERSION


def rss_mb(pid):
    with open(f"/proc/{pid}/status") as f:
        return int(f.read().split("VmRSS:")[1].split()[0]) / 1024


def test_a_client_that_does_not_read_its_replies_cannot_exhaust_the_servers_memory(
        server_factory):
    """400 steps of a 256-env pool sent without reading (300 MB of replies) are cut off at the
    unsent-reply cap: later steps are refused with an error naming the flag, those refused change
    nothing, the server's memory stays bounded, and once read the client may step again."""
    cap = 4_000_000
    server = server_factory(extra_args=["--max-unsent-reply-bytes", str(cap)])
    # A socket that takes one reply off the wire and then stops, like a client that never reads
    # (the client library's default queue would take a thousand).
    lazy = zmq.Context.instance().socket(zmq.DEALER)
    lazy.setsockopt(zmq.RCVHWM, 1)
    lazy.setsockopt(zmq.RCVBUF, 1 << 16)
    lazy.connect(server.endpoint)

    def call(request_id, payload=None, **body):
        header = pb.Request(protocol_version=PROTOCOL_VERSION, request_id=request_id,
                            **body).SerializeToString()
        lazy.send_multipart([header] if payload is None else [header, payload])
        assert lazy.poll(30000)
        frames = lazy.recv_multipart()
        response = pb.Response()
        response.ParseFromString(frames[0])
        assert response.status.code == pb.OK, response.status
        return response, frames[1:]

    made, _ = call(1000, make=pb.MakeRequest(config=pb.EnvConfig(env="SA", num_aircraft=20),
                                             num_envs=256, base_seed=1))
    call(1001, reset=pb.ResetRequest(pool_id=made.make.pool_id))
    request = pb.StepRequest(pool_id=made.make.pool_id)
    actions = np.zeros((256, 20, 2), np.float32).tobytes()
    rss_before = rss_mb(server.process.pid)
    for request_id in range(1, 401):
        envelope = pb.Request(protocol_version=PROTOCOL_VERSION, request_id=request_id)
        envelope.step.CopyFrom(request)
        lazy.send_multipart([envelope.SerializeToString(), actions])
    with Connection(server.endpoint, timeout_s=10) as other:
        deadline = time.monotonic() + 120
        asked = 1  # stats requests count themselves
        while other.call("stats", pb.StatsRequest()).requests < 2 + 400 + asked:
            assert time.monotonic() < deadline
            time.sleep(0.05)
            asked += 1
        grown = rss_mb(server.process.pid) - rss_before
        # Another client is served meanwhile.
        assert other.call("hello", pb.HelloRequest()).protocol_version == PROTOCOL_VERSION
    reply_mb = 256 * 20 * 36 * 4 / 1e6
    assert grown < 400 * reply_mb / 3, grown  # unbounded, all 400 replies would be held

    stepped, refused = 0, 0
    for request_id in range(1, 401):
        assert lazy.poll(30000)
        frames = lazy.recv_multipart()
        response = pb.Response()
        response.ParseFromString(frames[0])
        assert response.request_id == request_id  # every request answered, in order
        if response.status.code == pb.OK:
            stepped += 1
        else:
            assert response.status.code == pb.RESOURCE_EXHAUSTED
            message = response.status.message
            assert "--max-unsent-reply-bytes" in message and str(cap) in message, message
            refused += 1
    assert stepped >= 1 and refused >= 200, (stepped, refused)
    # The operator hears of it once, not once per refusal.
    logged = [line for line in server.stderr_lines if "bytes of replies unsent" in line]
    assert 1 <= len(logged) <= 3 and f"--max-unsent-reply-bytes={cap}" in logged[0], logged
    stats = call(1002, stats=pb.StatsRequest())[0].stats
    assert stats.env_steps == 256 * stepped  # the refused steps changed nothing
    out, blob = call(1003, actions, step=request)  # read up: the client may step again
    assert out.step.num_envs == 256 and len(blob) == 1
    assert len(blob[0]) > 256 * 20 * 36 * 4
    lazy.close(0)


def test_a_client_sending_faster_than_the_server_steps_is_held_back_not_queued_in_the_server(
        server_factory):
    """Big step requests sent without waiting: the server queues --max-queued-requests of them
    and stops reading the connection, so TCP pushes back and the client's own queue fills after a
    few dozen (the server used to take a thousand); every request sent is answered, in order."""
    server = server_factory(extra_args=["--max-queued-requests", "16"])
    eager = zmq.Context.instance().socket(zmq.DEALER)
    eager.setsockopt(zmq.SNDHWM, 4)
    eager.connect(server.endpoint)

    def answer():
        assert eager.poll(120000)
        response = pb.Response()
        response.ParseFromString(eager.recv_multipart()[0])
        assert response.status.code == pb.OK, response.status
        return response

    def send(request_id, **body):
        eager.send(pb.Request(protocol_version=PROTOCOL_VERSION, request_id=request_id,
                              **body).SerializeToString())

    send(1000, make=pb.MakeRequest(config=pb.EnvConfig(env="SA", num_aircraft=20),
                                   num_envs=4096, base_seed=1))
    pool_id = answer().make.pool_id
    send(1001, reset=pb.ResetRequest(pool_id=pool_id))
    answer()
    payload = pb.Request(protocol_version=PROTOCOL_VERSION, request_id=1,
                         step=pb.StepRequest(pool_id=pool_id))
    actions = np.zeros((4096, 20, 2), np.float32).tobytes()
    # Each takes the server tens of ms, so it falls behind at once. ~650 KB each: the kernel's
    # socket buffers on the two sides hold ten or so, the server 16, the client 4. Replies are
    # read as they come, so what counts is how far the sends get ahead of them, whatever the
    # machine's speed.
    sent, answered, ahead = 0, 0, 0
    deadline = time.monotonic() + 1.5
    while sent < 300 and time.monotonic() < deadline:
        payload.request_id = sent + 1
        try:
            eager.send_multipart([payload.SerializeToString(), actions], zmq.NOBLOCK)
            sent += 1
        except zmq.Again:
            time.sleep(0.001)
        while answered < sent and eager.poll(0):
            answered += 1
            assert answer().request_id == answered
        ahead = max(ahead, sent - answered)
    assert ahead < 100, ahead  # with ZeroMQ's default queue all 300 went in at once
    while answered < sent:
        answered += 1
        assert answer().request_id == answered
    eager.close(0)


@pytest.mark.parametrize("flag, says", [
    (["--threads", "0"], "--threads=0: must be in [1, 1024]"),
    (["--max-aircraft", "1"], "--max-aircraft=1: must be in [2, 4294967295]"),
    (["--max-request-bytes", "10"], "--max-request-bytes=10: must be >= 1024"),
    (["--idle-timeout-s", "0"], "--idle-timeout-s=0: must be > 0"),
    (["--log-lines-per-s", "-1"], "--log-lines-per-s=-1: must be a number >= 0"),
    (["--log-lines-per-s", "nan"], "--log-lines-per-s=nan: must be a number >= 0"),
    (["--log-burst", "0"], "--log-burst=0: must be in [1, 1000000]"),
    (["--max-unsent-reply-bytes", "-1"], "--max-unsent-reply-bytes=-1: must be >= 0"),
    (["--max-queued-requests", "0"], "--max-queued-requests=0: must be in [1, 1000000]"),
    (["--parent-pid", "-1"], "--parent-pid=-1: must be >= 0"),
    (["--cpus", "x"], '--cpus=x: CPU list "x": "x" is not a CPU number'),
    (["--cpus", "1-0"], '--cpus=1-0: CPU list "1-0": range "1-0" runs backwards'),
    (["--cpus", "1023"], "--cpus=1023: CPU 1023 is not one this process may run on"),
])
def test_bad_server_flags_exit_2_naming_the_flag(flag, says):
    import subprocess

    from conftest import SERVER_BIN

    out = subprocess.run([SERVER_BIN, "--bind", "tcp://127.0.0.1:0", *flag],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 2
    assert says in out.stderr
    # Only the wrong flag is named, not every flag the server checks.
    assert out.stderr.count("--") == 1, out.stderr

"""CURVE authentication against a real server: an authorised client is served; a client without
keys or with an unknown key gets nothing and changes nothing; a wrong server key is a clear
error within the timeout; a non-loopback bind without keys is refused unless --insecure."""

import subprocess
import time

import numpy as np
import pytest

import atcsim
from atcsim import AtcsimTimeout, Connection, CurveKeys, LocalServer
from atcsim._proto import pb
from atcsim.curve import main as keygen, read_key_file
from atcsim.local_server import find_server_binary

CONFIG = {"env": "SA", "num_aircraft": 5, "num_neighbours": 2}


@pytest.fixture
def keys(tmp_path):
    clients = tmp_path / "clients"
    for name in ("server", "learner", "stranger", "other_server"):
        keygen([name, "--dir", str(tmp_path)])
    clients.mkdir()
    (tmp_path / "learner.key").rename(clients / "learner.key")
    return tmp_path


@pytest.fixture
def server(keys):
    s = LocalServer(bind="tcp://127.0.0.1:0", extra_args=[
        "--curve-secret", str(keys / "server.key_secret"),
        "--authorized-clients", str(keys / "clients")])
    yield s
    s.stop()


def learner(keys, server_key="server.key", client="learner.key_secret"):
    return CurveKeys.from_files(str(keys / server_key), str(keys / client))


def pools(server, keys) -> int:
    with Connection(server.endpoint, timeout_s=10, curve=learner(keys)) as c:
        return c.call("stats", pb.StatsRequest()).pools


def test_keygen_writes_a_pair_in_libzmq_s_format_and_never_overwrites(keys):
    public, secret = read_key_file(str(keys / "server.key_secret"))
    assert read_key_file(str(keys / "server.key")) == (public, None) and len(secret) == 40
    assert (keys / "server.key_secret").stat().st_mode & 0o077 == 0  # its owner's only
    with pytest.raises(SystemExit, match="not overwritten"):
        keygen(["server", "--dir", str(keys)])


def test_an_authorised_client_is_served(server, keys):
    venv = atcsim.vector_env(CONFIG, 2, endpoint=server.endpoint, seed=3, curve=learner(keys))
    obs, _ = venv.reset()
    venv.step(venv.no_action())
    venv.close()
    plain = atcsim.vector_env(CONFIG, 2, seed=3)  # a private server, no keys
    assert np.array_equal(plain.reset()[0], obs)
    plain.close()


def test_clients_without_keys_or_with_an_unknown_key_get_nothing_and_change_nothing(server,
                                                                                   keys):
    for curve in (False, learner(keys, client="stranger.key_secret")):
        with Connection(server.endpoint, timeout_s=1.0, curve=curve) as c:
            with pytest.raises(AtcsimTimeout):
                c.call("make", pb.MakeRequest(config=pb.EnvConfig(env="SA", num_aircraft=5),
                                              num_envs=1))
    assert pools(server, keys) == 0
    deadline = time.monotonic() + 5
    while not any("unknown key" in line for line in server.stderr_lines):
        assert time.monotonic() < deadline, server.stderr_lines
        time.sleep(0.1)


def test_a_wrong_server_key_is_a_clear_error_within_the_timeout(server, keys):
    t0 = time.monotonic()
    with pytest.raises(AtcsimTimeout, match="check the server's public key"):
        atcsim.vector_env(CONFIG, 1, endpoint=server.endpoint, timeout_s=1.0,
                          curve=learner(keys, server_key="other_server.key"))
    assert time.monotonic() - t0 < 3.0


def test_keys_from_the_environment(server, keys, monkeypatch):
    monkeypatch.setenv("ATCSIM_CURVE_SERVER_KEY", str(keys / "server.key"))
    monkeypatch.setenv("ATCSIM_CURVE_CLIENT_KEY", str(keys / "learner.key_secret"))
    env = atcsim.parallel_env(CONFIG, endpoint=server.endpoint)
    env.reset(seed=1)
    env.close()
    private = atcsim.parallel_env(CONFIG)  # its own server needs no keys, whatever is set
    private.reset(seed=1)
    private.close()
    with LocalServer() as local:  # a local socket, as a learner's private server has
        atcsim.vector_env(CONFIG, 1, endpoint=local.endpoint).close()
    monkeypatch.delenv("ATCSIM_CURVE_CLIENT_KEY")
    with pytest.raises(ValueError, match="go together"):
        Connection(server.endpoint)


@pytest.mark.parametrize("args, says", [
    (["--bind", "tcp://0.0.0.0:0"], "can be reached from other machines"),
    (["--bind", "tcp://127.0.0.1:0", "--curve-secret", "x"], "go together"),
    (["--bind", "tcp://127.0.0.1:0", "--curve-secret", "{keys}/server.key",
      "--authorized-clients", "{keys}/clients"], "no secret-key"),
    (["--bind", "tcp://127.0.0.1:0", "--curve-secret", "{keys}/server.key_secret",
      "--authorized-clients", "{keys}/nowhere"], "nowhere"),
    (["--bind", "tcp://127.0.0.1:0", "--insecure=maybe"], "takes no value"),
])
def test_the_server_refuses_an_open_bind_without_keys_and_bad_key_files(keys, args, says):
    args = [a.format(keys=keys) for a in args]
    run = subprocess.run([find_server_binary(), *args], capture_output=True, text=True,
                         timeout=10)
    assert run.returncode == 2 and says in run.stderr, run.stderr


def test_insecure_serves_an_open_bind():
    s = LocalServer(bind="tcp://0.0.0.0:0", extra_args=["--insecure"])
    try:
        port = s.endpoint.rsplit(":", 1)[1]
        with Connection(f"tcp://127.0.0.1:{port}", timeout_s=10) as c:
            assert c.call("hello", pb.HelloRequest()).protocol_version == 2
    finally:
        s.stop()

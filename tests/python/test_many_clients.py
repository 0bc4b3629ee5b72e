"""Many clients at once, clean shutdown, and reclamation of a killed client's pool."""

import resource
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zmq

import atcsim
from atcsim import LocalServer
from atcsim._proto import pb
from atcsim.connection import PROTOCOL_VERSION, Connection


def test_32_clients_step_at_once(server_factory):
    server = server_factory(threads=2)
    errors, results = [], {}

    def client(k):
        try:
            env = atcsim.vector_env({"env": "SA", "num_aircraft": 6}, 2, endpoint=server.endpoint,
                                    seed=k)
            env.reset()
            total = 0
            for _ in range(60):
                _, r, _, _, info = env.step(env.no_action())
                total += int(info["active"].sum())
            results[k] = total
            env.close()
        except Exception as e:  # noqa: BLE001 - collected and asserted below
            errors.append(repr(e))

    threads = [threading.Thread(target=client, args=(k,)) for k in range(32)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert not errors
    assert len(results) == 32 and all(v > 0 for v in results.values())
    with Connection(server.endpoint) as c:
        stats = c.call("stats", pb.StatsRequest())
    assert stats.pools == 0  # every client closed its pool
    assert stats.env_steps == 32 * 2 * 60


def test_more_clients_than_the_usual_open_file_limit_are_all_served(tmp_path):
    """Started with the common soft limit of 1 024 open files, the server raises it to the hard
    limit, so 1 200 clients connected at once all get answers; before, the ones past about a
    thousand waited without an error."""
    from conftest import SERVER_BIN

    clients = 1200
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard != resource.RLIM_INFINITY and hard < 4 * clients:
        pytest.skip(f"the hard open-file limit ({hard}) leaves no room for {clients} clients")
    # This process holds the clients' sockets (two descriptors each).
    resource.setrlimit(resource.RLIMIT_NOFILE, (4 * clients, hard))
    wrapper = tmp_path / "atcsim-server-1024"
    wrapper.write_text(f'#!/bin/sh\nulimit -S -n 1024 && exec "{SERVER_BIN}" "$@"\n')
    wrapper.chmod(0o755)
    server = LocalServer(bind="tcp://127.0.0.1:0", binary=str(wrapper))
    context = zmq.Context()
    context.max_sockets = 2 * clients
    sockets = []
    try:
        pid = server.process.pid
        with open(f"/proc/{pid}/limits") as f:
            line = next(line for line in f if line.startswith("Max open files"))
        assert int(line.split()[3]) >= clients, line  # the soft limit, raised
        hello = pb.Request(protocol_version=PROTOCOL_VERSION, request_id=1, hello=pb.HelloRequest())
        for _ in range(clients):
            socket = context.socket(zmq.DEALER)
            socket.setsockopt(zmq.LINGER, 0)
            socket.connect(server.endpoint)
            socket.send(hello.SerializeToString())
            sockets.append(socket)
        deadline = time.monotonic() + 60
        answered = 0
        for socket in sockets:
            if socket.poll(max(1, int(1000 * (deadline - time.monotonic())))):
                response = pb.Response()
                response.ParseFromString(socket.recv())
                answered += response.status.code == pb.OK
        assert answered == clients
    finally:
        for socket in sockets:
            socket.close()
        context.term()
        server.stop()
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))


CHILD = """
import sys, atcsim
env = atcsim.vector_env({"env": "SA", "num_aircraft": 5}, 3, endpoint=sys.argv[1])
env.reset(seed=1)
env.step(env.no_action())
print("stepping", flush=True)
import os, signal
os.kill(os.getpid(), signal.SIGKILL)
"""


def test_a_killed_client_pool_is_reclaimed(server_factory):
    server = server_factory(extra_args=["--idle-timeout-s", "1"])
    child = subprocess.run([sys.executable, "-c", CHILD, server.endpoint], capture_output=True,
                           text=True, timeout=60)
    assert "stepping" in child.stdout and child.returncode == -9
    with Connection(server.endpoint) as c:
        deadline = time.time() + 15
        stats = c.call("stats", pb.StatsRequest())
        while stats.pools_reclaimed < 1 and time.time() < deadline:
            time.sleep(0.2)
            stats = c.call("stats", pb.StatsRequest())
        assert stats.pools_reclaimed == 1
        assert stats.pools == 0 and stats.envs == 0


def test_sigterm_and_sigint_stop_cleanly(server_factory):
    for sig in ("terminate", "interrupt"):
        server = server_factory()
        with Connection(server.endpoint) as c:
            c.call("make", pb.MakeRequest(config=pb.EnvConfig(env="SA", num_aircraft=5),
                                          num_envs=1))
        if sig == "terminate":
            server.process.terminate()
        else:
            server.process.send_signal(2)
        assert server.process.wait(10) == 0
        assert "stopped" in server.process.stdout.read()

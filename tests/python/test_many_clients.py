"""Many clients at once, clean shutdown, and reclamation of a killed client's pool."""

import subprocess
import sys
import threading
import time

import numpy as np

import atcsim
from atcsim._proto import pb
from atcsim.connection import Connection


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

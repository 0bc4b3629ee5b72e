"""Faults around the client: a server killed mid-episode, a server stopped with requests in
flight, and a private server whose client is killed."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import atcsim
from atcsim import AtcsimError, LocalServer

CONFIG = {"env": "SA", "num_aircraft": 10, "num_neighbours": 4}


def gone(pid: int) -> bool:
    """Whether a process has exited (a zombie nobody reaped counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def test_a_killed_server_is_an_error_within_the_timeout_and_a_restarted_one_serves_again():
    server = LocalServer(bind="tcp://127.0.0.1:0")
    endpoint = server.endpoint
    venv = atcsim.vector_env(CONFIG, 2, endpoint=endpoint, seed=5, timeout_s=2.0)
    first, _ = venv.reset()
    venv.step(venv.no_action())
    server.process.kill()
    server.process.wait()
    t0 = time.monotonic()
    with pytest.raises(AtcsimError):
        venv.step(venv.no_action())
    assert time.monotonic() - t0 < 4.0  # the timeout, not a hang
    t0 = time.monotonic()
    venv.close()  # its pool is gone with the server: closing neither hangs nor raises
    assert time.monotonic() - t0 < 4.0
    server.stop()
    restarted = LocalServer(bind=endpoint)  # the same endpoint
    try:
        again = atcsim.vector_env(CONFIG, 2, endpoint=endpoint, seed=5, timeout_s=2.0)
        obs, _ = again.reset()
        assert np.array_equal(obs, first)  # the same seeds, the same bits
        again.step(again.no_action())
        again.close()
    finally:
        restarted.stop()


def test_sigterm_answers_the_requests_in_flight_then_exits_0():
    server = LocalServer(bind="tcp://127.0.0.1:0", threads=1)
    envs = [atcsim.vector_env({**CONFIG, "num_aircraft": 20}, 256, endpoint=server.endpoint,
                              seed=k, timeout_s=10.0) for k in range(3)]
    for venv in envs:
        venv.reset()
    handles = [venv.step_async(venv.no_action()) for venv in envs]  # queued behind each other
    server.process.send_signal(signal.SIGTERM)
    for venv, handle in zip(envs, handles):
        obs, reward, terminated, truncated, info = venv.step_wait(handle)
        assert obs.shape[:2] == (256, 20) and info["active"].any()
    assert server.process.wait(10) == 0
    for venv in envs:
        venv.close()
    server.stop()


CHILD = """
import sys, time
import atcsim
server = atcsim.LocalServer()
print(server.process.pid, flush=True)
time.sleep(600)
"""


def test_a_private_server_does_not_outlive_its_client():
    child = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True)
    server_pid = None
    try:
        server_pid = int(child.stdout.readline())
        assert not gone(server_pid)
        child.kill()  # no chance to stop its server
        child.wait()
        deadline = time.monotonic() + 10
        while not gone(server_pid) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert gone(server_pid)
    finally:
        child.kill()
        if server_pid is not None and not gone(server_pid):
            os.kill(server_pid, signal.SIGKILL)

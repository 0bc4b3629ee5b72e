"""Same seeds, same bits: across two server processes with different thread counts, and against
the in-process core."""

import subprocess

import numpy as np
import pytest

import atcsim
from conftest import BUILD


def rollout(endpoint, name, steps=300):
    env = atcsim.vector_env({"env": name, "num_aircraft": 10}, 16, endpoint=endpoint, seed=77)
    rng = np.random.default_rng(0)
    obs, _ = env.reset()
    chunks = [obs.tobytes()]
    for _ in range(steps):
        a = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        chunks += [obs.tobytes(), r.tobytes(), term.tobytes(), trunc.tobytes(),
                   info["active"].tobytes(), repr(info["episodes"]).encode()]
    env.close()
    return b"".join(chunks)


@pytest.mark.parametrize("name", ["SA", "PL20", "RE"])
def test_thread_count_does_not_change_results(server_factory, name):
    one, four = server_factory(threads=1), server_factory(threads=4)
    assert rollout(one.endpoint, name) == rollout(four.endpoint, name)


@pytest.mark.parametrize("name", ["SA", "PA", "PL5", "PL20", "RE"])
def test_client_receives_what_the_core_computes(server, tmp_path, name):
    env = atcsim.vector_env({"env": name, "num_aircraft": 7, "num_neighbours": 3}, 1,
                            endpoint=server.endpoint)
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, (120, 7, env.spec.action_dim)).astype(np.float32)
    actions.tofile(tmp_path / "actions.f32")
    subprocess.run([str(BUILD / "atcsim-rollout"), "--env", name, "--aircraft", "7",
                    "--neighbours", "3", "--seed", "4242", "--actions",
                    str(tmp_path / "actions.f32"), "--out", str(tmp_path / "core.f32")],
                   check=True)
    core = np.fromfile(tmp_path / "core.f32", dtype=np.float32)
    obs, _ = env.reset(seed=4242)
    wire = [obs[0].ravel(), np.zeros(7, np.float32)]
    for k in range(120):
        obs, r, term, trunc, info = env.step(actions[k:k + 1])
        if info["autoreset"][0]:
            break
        wire += [obs[0].ravel(), r[0]]
    wire = np.concatenate(wire)
    assert wire.size > 7 * 50
    assert np.array_equal(wire, core[:wire.size])
    env.close()

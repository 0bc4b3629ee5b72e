"""Snapshots over the protocol: get_state / set_state on the vector env and the PettingZoo env,
between pools on servers with different thread counts, and what they refuse."""

import numpy as np
import pytest

import atcsim

CONFIG = {"env": "SA", "num_aircraft": 10, "pilot_delay_steps": 2}


def random_actions(rng, venv, count=None):
    shape = ((count or venv.num_envs), venv.num_agents, venv.spec.action_dim)
    return rng.uniform(-1, 1, shape).astype(np.float32)


def same(a, b):
    """Two step results, bit for bit (env ids aside)."""
    for x, y in zip(a[:4], b[:4]):
        assert x.tobytes() == y.tobytes()
    ia, ib = a[4], b[4]
    for key in ("active", "present", "autoreset"):
        assert ia[key].tobytes() == ib[key].tobytes()
    strip = [{k: v for k, v in e.items() if k != "env_id"} for e in ia["episodes"]]
    assert strip == [{k: v for k, v in e.items() if k != "env_id"} for e in ib["episodes"]]


def test_a_restored_env_steps_as_the_original_on_another_server(server_factory):
    one, two = server_factory(threads=1), server_factory(threads=2)
    rng = np.random.default_rng(3)
    with atcsim.vector_env(CONFIG, 6, endpoint=one.endpoint, seed=4) as original, \
            atcsim.vector_env(CONFIG, 3, endpoint=two.endpoint, seed=9) as copy:
        original.reset()
        copy.reset()
        for _ in range(30):
            last = original.step(random_actions(rng, original))
        states = original.get_state(env_ids=[5, 0, 3])
        assert len(states) == 3 and all(isinstance(s, bytes) for s in states)
        obs, info = copy.set_state(states)
        for b, e in enumerate([5, 0, 3]):
            active = info["active"][b]
            assert (active == last[4]["present"][e]).all()
            assert obs[b][active].tobytes() == last[0][e][active].tobytes()
        # Past the ends of episodes and their autoresets: the same bits all the way.
        for _ in range(300):
            actions = random_actions(rng, copy)
            same(original.step(actions, env_ids=[5, 0, 3]), copy.step(actions))
        assert copy.get_state() == original.get_state(env_ids=[5, 0, 3])


def test_a_snapshot_taken_twice_replays_the_same_future(server):
    with atcsim.vector_env(CONFIG, 2, endpoint=server.endpoint, seed=1) as venv:
        venv.reset()
        rng = np.random.default_rng(0)
        for _ in range(10):
            venv.step(random_actions(rng, venv))
        saved = venv.get_state()
        actions = [random_actions(rng, venv) for _ in range(20)]
        first = [venv.step(a) for a in actions]
        venv.set_state(saved)
        for a, before in zip(actions, first):
            same(venv.step(a), before)


def test_snapshots_that_do_not_fit_are_refused_and_change_nothing(server):
    with atcsim.vector_env(CONFIG, 2, endpoint=server.endpoint) as venv, \
            atcsim.vector_env(dict(CONFIG, pilot_delay_steps=3), 1,
                              endpoint=server.endpoint) as other:
        venv.reset()
        other.reset()
        good = venv.get_state()
        with pytest.raises(atcsim.AtcsimError, match="pilot_delay_steps is 3 there") as foreign:
            venv.set_state([good[0], other.get_state()[0]])
        assert foreign.value.code == "INVALID_ARGUMENT" and foreign.value.field == "states[1]"
        damaged = bytearray(good[1])
        damaged[len(damaged) // 2] ^= 4
        with pytest.raises(atcsim.AtcsimError, match="damaged") as bad:
            venv.set_state([good[0], bytes(damaged)])
        assert bad.value.field == "states[1]"
        with pytest.raises(atcsim.AtcsimError, match="not an atcsim env snapshot"):
            venv.set_state([b"pickle", good[1]])
        with pytest.raises(atcsim.AtcsimError) as count:
            venv.set_state([good[0]])
        assert count.value.field == "states.size"
        with pytest.raises(TypeError, match=r"states\[0\] must be bytes"):
            venv.set_state([3, good[1]])
        assert venv.get_state() == good


def test_set_state_writes_into_a_reply_slot_in_a_shared_memory_pool(server):
    with atcsim.vector_env("SA", 64, endpoint=server.endpoint, shared_memory=True) as venv:
        venv.reset(seed=2)
        venv.step(venv.no_action())
        states = venv.get_state()
        viewed = venv._pool.shared_slots.viewed
        obs, info = venv.set_state(states)
        assert venv._pool.shared_slots.viewed == viewed + 1
        assert obs.shape == (64, 15, 36) and info["active"].all()


def test_the_pettingzoo_env_restores_its_agents_and_their_future(server):
    env = atcsim.parallel_env(CONFIG, endpoint=server.endpoint, seed=2)
    twin = atcsim.parallel_env(CONFIG, endpoint=server.endpoint, seed=8)
    try:
        env.reset()
        twin.reset()
        rng = np.random.default_rng(1)
        act = lambda e: {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in e.agents}
        while len(env.agents) == len(env.possible_agents):
            env.step(act(env))
        obs, infos = twin.set_state(env.get_state())
        assert twin.agents == env.agents and set(obs) == set(infos) == set(env.agents)
        while env.agents:
            actions = act(env)
            o1, r1, term1, trunc1, _ = env.step(actions)
            o2, r2, term2, trunc2, _ = twin.step(actions)
            assert r1 == r2 and term1 == term2 and trunc1 == trunc2
            assert all(o1[a].tobytes() == o2[a].tobytes() for a in o1)
            assert twin.agents == env.agents
        ended = env.get_state()
        twin.set_state(ended)
        assert twin.agents == []
    finally:
        env.close()
        twin.close()

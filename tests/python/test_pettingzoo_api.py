"""PettingZoo's own API and seed checkers against the real server."""

import dataclasses
import os
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from pettingzoo.utils.conversions import parallel_to_aec

import atcsim
from conftest import ENV_NAMES


@pytest.mark.parametrize("name", ENV_NAMES)
@pytest.mark.parametrize("termination", ["individual", "global"])
def test_parallel_api(server, name, termination):
    env = atcsim.parallel_env({"env": name, "num_aircraft": 6, "num_neighbours": 2,
                               "termination": termination}, endpoint=server.endpoint)
    parallel_api_test(env, num_cycles=400)
    env.close()


@pytest.mark.parametrize("name", ["SA", "PL20"])
def test_parallel_seed(server, name):
    config = {"env": name, "num_aircraft": 8}
    parallel_seed_test(lambda: atcsim.parallel_env(config, endpoint=server.endpoint))


def test_spaces_come_from_the_spec(server):
    env = atcsim.parallel_env({"env": "SA", "num_aircraft": 5, "num_neighbours": 4},
                              endpoint=server.endpoint)
    assert env.possible_agents == [f"aircraft_{i}" for i in range(5)]
    obs_space = env.observation_space("aircraft_0")
    assert obs_space.shape == (36,)
    assert obs_space.low[4] == 0 and obs_space.high[4] == 1  # neighbour0.present is a flag
    assert np.isfinite(obs_space.low).all() and np.isfinite(obs_space.high).all()
    assert obs_space.high[3] == 500  # own.speed: the top of the generator's speed band
    assert env.action_space("aircraft_3").shape == (2,)
    assert env.spec.action_names == ["priority", "turn"]
    obs, infos = env.reset(seed=1)
    assert set(obs) == set(env.possible_agents)
    assert obs["aircraft_0"].dtype == np.float32
    env.close()


@pytest.mark.parametrize("name", ENV_NAMES)
def test_observations_lie_in_the_space(server, name):
    env = atcsim.parallel_env({"env": name, "num_aircraft": 8}, endpoint=server.endpoint)
    obs, _ = env.reset(seed=5)
    steps = 0
    while env.agents:
        for agent, o in obs.items():
            assert env.observation_space(agent).contains(o), (agent, o)
        # Full turns, all one way: the aircraft wander as far as the horizon lets them.
        obs, *_ = env.step({a: env.action_space(a).high for a in env.agents})
        steps += 1
    assert steps > 10
    env.close()


def test_aec_api_test_passes_without_warnings(server):
    """PettingZoo's AEC checker through its parallel-to-AEC wrapper: no warning (it warns about
    infinite observation bounds, among other things)."""
    env = parallel_to_aec(atcsim.parallel_env({"env": "SA", "num_aircraft": 6},
                                              endpoint=server.endpoint))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        api_test(env, num_cycles=200)
    assert [str(w.message) for w in caught] == []
    env.close()


def test_episode_metrics_arrive_in_the_last_step(server):
    env = atcsim.parallel_env({"env": "PA", "num_aircraft": 5}, endpoint=server.endpoint)
    env.reset(seed=4)
    infos = {}
    while env.agents:
        _, _, _, _, infos = env.step({a: np.zeros(1, np.float32) for a in env.agents})
    episode = next(iter(infos.values()))["episode"]
    assert episode["terminated"] and episode["aircraft_exited"] == 5
    assert episode["actions"] == 0 and episode["seed"] == 4
    env.close()


def test_global_mode_exits_are_not_terminal_for_learning(server):
    env = atcsim.parallel_env({"env": "SA", "num_aircraft": 6, "termination": "global"},
                              endpoint=server.endpoint)
    env.reset(seed=2)
    none = {a: np.array([-1, 0], np.float32) for a in env.possible_agents}
    saw_exit = False
    while env.agents:
        live = list(env.agents)
        _, _, terms, _, infos = env.step({a: none[a] for a in live})
        for a in live:
            if terms[a] and env.agents:  # gone before the episode's end
                saw_exit = True
                assert infos[a]["terminal"] is False
    assert saw_exit
    env.close()


def test_embedded_default_starts_and_stops_a_private_server():
    env = atcsim.parallel_env({"env": "SA", "num_aircraft": 5})
    process = env._server.process
    assert env._server.endpoint.startswith("ipc://")
    env.reset(seed=0)
    env.step({a: env.action_space(a).sample() for a in env.agents})
    env.close()
    assert process.poll() == 0  # SIGTERM: clean shutdown


def test_reset_to_a_test_scenario_is_reproducible(server):
    env = atcsim.parallel_env({"env": "SA", "num_aircraft": 10}, endpoint=server.endpoint)
    a, _ = env.reset(options={"scenario_set": "test", "scenario_index": 3})
    env.reset(seed=99)
    b, _ = env.reset(options={"scenario_set": "test", "scenario_index": 3})
    assert all(np.array_equal(a[k], b[k]) for k in a)
    env.close()


def test_every_form_of_action_steps_as_its_joint_action_does(server):
    """Arrays, lists, tuples, scalars that broadcast, a mix of them, and a subset of the agents
    in any order: each step must give what the batched path gives for the same joint action."""
    config = {"env": "SA", "num_aircraft": 6, "num_neighbours": 2}
    env = atcsim.parallel_env(config, endpoint=server.endpoint)
    twin = atcsim.vector_env(config, 1, endpoint=server.endpoint)
    env.reset(seed=5)
    twin.reset(seed=5)
    rng = np.random.default_rng(0)
    none = env.spec.no_action()
    forms = [lambda a: a, lambda a: a.tolist(), lambda a: tuple(a.tolist()),
             lambda a: float(a[0]), lambda a: a if rng.random() < 0.5 else float(a[1])]
    for k in range(60):
        if not env.agents:
            break
        agents = list(env.agents)
        if k % 3 == 2:  # a subset, out of order: the others take no action
            agents = [agents[i] for i in rng.permutation(len(agents))[:max(1, len(agents) // 2)]]
        drawn = {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in agents}
        form = forms[k % len(forms)]
        actions = {a: form(v) for a, v in drawn.items()}
        joint = np.tile(none, (1, 6, 1))
        for a, value in actions.items():
            joint[0, env._index[a]] = np.asarray(value, dtype=np.float32)
        live = list(env.agents)
        obs, rewards, _, truncations, infos = env.step(actions)
        t_obs, t_reward, t_term, t_trunc, _ = twin.step(joint)
        assert list(obs) == live
        for a in live:
            i = env._index[a]
            assert np.array_equal(obs[a], t_obs[0, i])
            assert rewards[a] == float(t_reward[0, i]) and type(rewards[a]) is float
            assert truncations[a] is bool(t_trunc[0, i])
            assert infos[a]["terminal"] is bool(t_term[0, i])
    with pytest.raises(KeyError, match="unknown agent 'aircraft_9'"):
        env.step({"aircraft_9": np.zeros(2, np.float32)})
    if env.agents:
        with pytest.raises(ValueError):
            env.step({a: np.zeros(3, np.float32) for a in env.agents})  # one value too many
        env.step({a: none for a in env.agents})  # refused before sending: still in step
        twin.step(np.tile(none, (1, 6, 1)))
    env.close()
    twin.close()


def test_per_agent_values_come_from_each_agents_own_row(server):
    """The server gives every active agent the same reward, so a reply of the real server cannot
    tell an agent's row from its neighbour's. Here the pool's reply is the real one with distinct
    values per row, given once some agents have left (so that an agent's position in ``agents``
    is no longer its row): each agent must get its own row's reward, truncation and termination,
    and its own row of the reset's observations."""
    env = atcsim.parallel_env({"env": "SA", "num_aircraft": 6, "num_neighbours": 2},
                              endpoint=server.endpoint)
    obs, _ = env.reset(seed=3)
    twin = atcsim.vector_env({"env": "SA", "num_aircraft": 6, "num_neighbours": 2}, 1,
                             endpoint=server.endpoint)
    t_obs, _ = twin.reset(seed=3)
    for a, i in env._index.items():
        assert np.array_equal(obs[a], t_obs[0, i])
    twin.close()
    none = env.spec.no_action()
    while env.agents and env.agents == env.possible_agents[:len(env.agents)]:
        env.step({a: none for a in env.agents})
    live = list(env.agents)
    assert len(live) >= 2  # an agent before the last has left, and two are still flying
    rows = [env._index[a] for a in live]
    real_step = env._pool.step

    def step_with_distinct_rows(actions, env_ids=None):
        batch = real_step(actions, env_ids)
        reward = np.arange(6, dtype=np.float32)[None] + 0.5
        truncated = np.zeros((1, 6), bool)
        truncated[0, rows[0]] = True
        present = np.ones((1, 6), bool)
        present[0, rows[-1]] = False
        return dataclasses.replace(batch, reward=reward, truncated=truncated, present=present,
                                   episodes=[])

    env._pool.step = step_with_distinct_rows
    _, rewards, terminations, truncations, _ = env.step({a: none for a in live})
    assert rewards == {a: i + 0.5 for a, i in zip(live, rows)}
    assert truncations == {a: a == live[0] for a in live}
    assert terminations == {a: a == live[-1] for a in live}
    assert env.agents == live[1:-1]
    env._pool.step = real_step
    env.close()


def test_an_env_dropped_without_close_stops_its_private_server():
    import gc
    import weakref
    env = atcsim.parallel_env({"env": "SA", "num_aircraft": 4})
    process = env._server.process
    assert env.observation_space("aircraft_0") is env.observation_space("aircraft_0")
    assert env.action_space("aircraft_1") is env.action_space("aircraft_1")
    alive = weakref.ref(env)
    del env
    gc.collect()
    assert alive() is None  # nothing (no method cache) holds it
    assert process.wait(timeout=10) == 0


def test_render_rgb_array_draws_the_sector(server):
    env = atcsim.parallel_env({"env": "SA", "num_aircraft": 6}, endpoint=server.endpoint,
                              render_mode="rgb_array")
    env.reset(seed=3)
    first = env.render()
    assert first.shape == (512, 512, 3) and first.dtype == np.uint8
    coloured = (first.max(-1) - first.min(-1)) > 60
    assert coloured.sum() > 6 * 20  # six aircraft's dots and exit crosses
    for _ in range(20):
        env.step({a: env.action_space(a).sample() for a in env.agents})
    later = env.render()
    assert ((later.max(-1) - later.min(-1)) > 60).sum() > coloured.sum()  # the tracks grew
    env.close()


def test_pettingzoo_render_test(server):
    """PettingZoo's render checker, an AEC one, through its parallel-to-AEC wrapper. It first
    makes the env with render_mode "human" only to read the metadata; atcsim refuses a mode it
    lacks, so that one call gets None."""
    from pettingzoo.test import render_test

    def make(render_mode=None):
        return parallel_to_aec(atcsim.parallel_env(
            {"env": "PL5", "num_aircraft": 5}, endpoint=server.endpoint,
            render_mode=None if render_mode == "human" else render_mode))
    render_test(make)


def test_render_mode_is_checked(server):
    with pytest.raises(ValueError, match="unknown render_mode 'human'; one of None, 'rgb_array'"):
        atcsim.parallel_env("SA", endpoint=server.endpoint, render_mode="human")
    env = atcsim.parallel_env("SA", endpoint=server.endpoint)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert env.render_mode is None and env.render() is None
    env.close()


@pytest.mark.parametrize("private", [False, True])
def test_an_env_pickles_to_a_fresh_connection(server, private):
    import pickle
    env = atcsim.parallel_env({"env": "SA", "num_aircraft": 6}, seed=9,
                              endpoint=None if private else server.endpoint)
    first, _ = env.reset()
    copy = pickle.loads(pickle.dumps(env))
    if private:  # its own private server, not the original's
        assert copy._server is not None and copy._server.endpoint != env._server.endpoint
    else:
        assert copy._server is None and copy._connection is not env._connection
    again, _ = copy.reset()  # the same seed: the same first scenario
    for agent in env.possible_agents:
        np.testing.assert_array_equal(first[agent], again[agent])
    env.step({a: env.action_space(a).sample() for a in env.agents})  # both still work
    copy.step({a: copy.action_space(a).sample() for a in copy.agents})
    env.close()
    copy.close()


def test_unpickling_against_a_server_that_is_gone_fails_in_time(server_factory):
    import pickle
    import time
    gone = server_factory()
    env = atcsim.parallel_env("SA", endpoint=gone.endpoint, timeout_s=2.0)
    data = pickle.dumps(env)
    env.close()
    gone.stop()
    t0 = time.monotonic()
    with pytest.raises(atcsim.AtcsimError):
        pickle.loads(data)
    assert time.monotonic() - t0 < 6.0

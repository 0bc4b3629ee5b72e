"""atcsim.gymnasium_vector_env: a gymnasium.vector.VectorEnv that Gymnasium's own vector
wrappers run on, against a real server."""

import pickle

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers.vector import NormalizeObservation, RecordEpisodeStatistics

import atcsim

CONFIG = {"env": "SA", "num_aircraft": 6, "num_neighbours": 2}


@pytest.fixture
def genv(server):
    env = atcsim.gymnasium_vector_env(CONFIG, 3, endpoint=server.endpoint)
    yield env
    env.close()


def no_action(env):
    return np.tile(env.atcsim_spec.no_action(), (env.num_envs, env.atcsim_spec.num_agents, 1))


def test_it_is_a_gymnasium_vector_env(genv):
    assert isinstance(genv, gymnasium.vector.VectorEnv)
    assert genv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert genv.single_observation_space.shape == (6, 20)
    assert genv.single_action_space.shape == (6, 2)
    assert genv.observation_space.shape == (3, 6, 20)
    obs, info = genv.reset(seed=1)
    assert genv.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = genv.step(genv.action_space.sample())
    assert genv.observation_space.contains(obs)
    assert reward.shape == terminated.shape == truncated.shape == (3,)
    assert info["agent_reward"].shape == info["active"].shape == (3, 6)
    active = info["active"].astype(bool)
    for e in range(3):  # the mean over the aircraft that took part
        assert reward[e] == pytest.approx(info["agent_reward"][e][active[e]].mean())


def test_the_reward_is_the_envs_shared_reward(genv):
    """With the shared reward, RecordEpisodeStatistics' return of each finished episode is the
    server's episode return, and its length the episode's steps."""
    env = RecordEpisodeStatistics(genv)
    env.reset(seed=2)
    finished = 0
    while finished < 4:
        _, _, terminated, truncated, info = env.step(no_action(genv))
        ended = {e["env_id"]: e for e in info["episodes"] if not e["closed_by_autoreset"]}
        assert set(np.flatnonzero(terminated | truncated)) == set(ended)
        for e, metrics in ended.items():
            assert info["_episode"][e]
            assert info["episode"]["r"][e] == pytest.approx(metrics["episode_return"], rel=1e-4)
            assert info["episode"]["l"][e] == metrics["steps"]
            finished += 1


def test_autoreset_is_next_step(genv):
    genv.reset(seed=3)
    done = np.zeros(3, bool)
    while not done.any():
        _, _, terminated, truncated, _ = genv.step(no_action(genv))
        done = terminated | truncated
    obs, reward, terminated, truncated, info = genv.step(genv.action_space.sample())
    assert (info["autoreset"].astype(bool) == done).all()
    assert (reward[done] == 0).all() and not (terminated | truncated)[done].any()
    assert (info["agent_reward"][done] == 0).all()


def test_normalize_observation_runs_on_it(genv):
    env = NormalizeObservation(genv)
    env.reset(seed=4)
    for _ in range(20):
        obs, *_ = env.step(no_action(genv))
    assert env.obs_rms.mean.shape == (6, 20) and np.isfinite(obs).all()
    assert env.obs_rms.count > 20


def test_reset_mask_resets_only_those_envs(genv):
    first, _ = genv.reset(seed=5)
    for _ in range(3):
        genv.step(no_action(genv))
    moved, *_ = genv.step(no_action(genv))
    again, _ = genv.reset(seed=5, options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(again[1], first[1])  # seed 5 + 1 again
    np.testing.assert_array_equal(again[[0, 2]], moved[[0, 2]])
    with pytest.raises(ValueError, match="reset_mask must be a bool array of shape"):
        genv.reset(options={"reset_mask": np.array([1, 0, 1])})


def test_it_pickles_to_a_fresh_connection(genv):
    first, _ = genv.reset(seed=6)
    copy = pickle.loads(pickle.dumps(genv))
    again, _ = copy.reset(seed=6)
    np.testing.assert_array_equal(first, again)
    copy.close()

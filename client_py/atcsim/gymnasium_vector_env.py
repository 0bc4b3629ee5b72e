"""A Gymnasium vector env: each sub-env is one scenario, flown by one joint action."""

from __future__ import annotations

from typing import Any, Dict, Optional

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from atcsim.remote_pool import remake
from atcsim.spec import ConfigLike
from atcsim.vector_env import AtcsimVectorEnv


class AtcsimGymnasiumVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` scenarios as a ``gymnasium.vector.VectorEnv``, for Gymnasium's vector
    wrappers and for learners that treat the sector as one agent.

    A sub-env's observation is every aircraft's, [A, obs_dim] (zeros in an absent aircraft's
    row), and its action the joint one, [A, action_dim]. Its reward is the mean over the
    aircraft that took part in the step of their rewards (with the default shared reward, the
    env's reward, whose sum over an episode is the episode return); it terminates when every
    aircraft has exited and truncates at the time limit. Autoreset is Gymnasium's next-step
    mode: the step after an episode ends resets that sub-env, ignoring its action, with reward
    0. Each agent's own arrays are in ``info``: ``agent_reward``, ``agent_terminated``,
    ``agent_truncated`` [E, A], ``active`` and ``present`` [E, A], ``autoreset`` [E], and
    ``episodes``, the metrics of the episodes that ended. The multi-agent batched API, with
    per-agent rewards and flags, is ``atcsim.vector_env``; ``atcsim_env`` is the one below.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, config: ConfigLike, num_envs: int, **kwargs):
        """``kwargs`` as ``atcsim.vector_env``'s (endpoint, seed, threads, timeout_s, ...)."""
        self._init_args = {"config": dict(config) if not isinstance(config, str) else config,
                           "num_envs": num_envs, **kwargs}
        self.atcsim_env = AtcsimVectorEnv(config, num_envs, **kwargs)
        self.num_envs = num_envs
        spec = self.atcsim_spec = self.atcsim_env.spec
        agent_obs = spec.observation_space()
        a = spec.num_agents
        self.single_observation_space = gymnasium.spaces.Box(
            np.tile(agent_obs.low, (a, 1)), np.tile(agent_obs.high, (a, 1)), dtype=np.float32)
        self.single_action_space = gymnasium.spaces.Box(
            spec.action_low, spec.action_high, (a, spec.action_dim), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._obs = np.zeros(self.observation_space.shape, np.float32)

    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
        """Resets every sub-env, or those of ``options["reset_mask"]`` (bool [E]); ``seed``:
        sub-env e gets seed + e. Other options as ``vector_env``'s (``scenario_set``,
        ``scenario_indices``)."""
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is not None:
            mask = np.asarray(mask)
            if mask.shape != (self.num_envs,) or mask.dtype != np.bool_:
                raise ValueError(f"reset_mask must be a bool array of shape ({self.num_envs},), "
                                 f"got {mask.dtype} {mask.shape}")
            options["env_ids"] = np.flatnonzero(mask).tolist()
            if seed is not None:  # as Gymnasium's own vector envs: sub-env e gets seed + e
                seed = [int(seed) + e for e in options["env_ids"]]
        obs, info = self.atcsim_env.reset(seed=seed, options=options)
        ids = info["env_ids"]
        self._obs[ids] = obs
        return self._obs.copy(), self._agent_info(info, None, None, None)

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.atcsim_env.step(
            np.asarray(actions, dtype=np.float32))
        active = info["active"]
        count = active.sum(1)
        team_reward = np.where(count > 0, (reward * active).sum(1) / np.maximum(count, 1), 0.0)
        env_terminated = np.zeros(self.num_envs, bool)
        env_truncated = np.zeros(self.num_envs, bool)
        for e in info["episodes"]:
            if not e["closed_by_autoreset"]:
                env_terminated[e["env_id"]] = e["terminated"]
                env_truncated[e["env_id"]] = e["truncated"]
        self._obs[:] = obs
        return (self._obs.copy(), team_reward, env_terminated, env_truncated,
                self._agent_info(info, reward, terminated, truncated))

    def _agent_info(self, info, reward, terminated, truncated) -> Dict[str, Any]:
        out = {"active": info["active"], "present": info["present"],
               "autoreset": info["autoreset"], "episodes": info["episodes"]}
        if reward is not None:
            out.update(agent_reward=reward, agent_terminated=terminated,
                       agent_truncated=truncated)
        return out

    def __reduce__(self):
        return (remake, (type(self), self._init_args))

    def close_extras(self, **kwargs):
        self.atcsim_env.close()

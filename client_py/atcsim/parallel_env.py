"""A PettingZoo ParallelEnv over one remote env."""

from __future__ import annotations

import functools
from typing import Any, Dict, Optional

import numpy as np
from pettingzoo import ParallelEnv

from atcsim.connection import Connection
from atcsim.local_server import LocalServer
from atcsim.remote_pool import RemotePool, close_quietly
from atcsim.spec import ConfigLike


class AtcsimParallelEnv(ParallelEnv):
    """Agents are aircraft, ``aircraft_0`` ... ``aircraft_{M-1}``; an agent leaves ``agents`` in
    the step its aircraft reaches its exit (terminated) or at the time limit (truncated).

    ``terminations`` follow PettingZoo: True when the agent is gone. The learning flag of the
    env's termination mode (DESIGN §2: in global mode an exit is not terminal) is in
    ``infos[agent]["terminal"]``; the finished episode's metrics are in
    ``infos[agent]["episode"]`` in its last step.

    ``reset(seed=s)`` plays the scenario generated from seed ``s``; ``reset()`` the env's next
    seed; ``reset(options={"scenario_set": "test", "scenario_index": 7})`` a fixed scenario.
    """

    metadata = {"name": "atcsim_v1", "render_modes": []}

    def __init__(self, config: ConfigLike, endpoint: Optional[str] = None, seed: int = 0,
                 timeout_s: float = 60.0, spin_us: float = 0.0, with_state: bool = False,
                 shared_memory: Optional[bool] = None):
        self._server = LocalServer() if endpoint is None else None
        self._connection = Connection(self._server.endpoint if self._server else endpoint,
                                      timeout_s=timeout_s, spin_us=spin_us)
        try:
            self._pool = RemotePool(self._connection, config, 1, base_seed=seed,
                                    with_state=with_state, shared_memory=shared_memory)
        except Exception:
            self.close()
            raise
        self.spec = self._pool.spec
        self.possible_agents = [f"aircraft_{i}" for i in range(self.spec.num_agents)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._no_action = self.spec.no_action()
        self._obs_space = self.spec.observation_space()
        self._act_space = self.spec.action_space()
        self.state_array: Optional[np.ndarray] = None  # [A, 4] when with_state

    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent):
        return self._obs_space if agent in self._index else None

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent):
        return self._act_space if agent in self._index else None

    def reset(self, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
        options = options or {}
        if "scenario_set" in options:
            batch = self._pool.reset(scenario_set=options["scenario_set"],
                                     scenario_indices=[int(options.get("scenario_index", 0))])
        elif seed is not None:
            batch = self._pool.reset(seeds=[int(seed)])
        else:
            batch = self._pool.reset()
        self.agents = list(self.possible_agents)
        self.state_array = batch.state[0] if batch.state is not None else None
        obs = {a: batch.obs[0, i] for a, i in self._index.items()}
        return obs, {a: {} for a in self.agents}

    def step(self, actions: Dict[str, Any]):
        joint = np.tile(self._no_action, (1, self.spec.num_agents, 1))
        for agent, action in actions.items():
            if agent not in self._index:
                raise KeyError(f"unknown agent {agent!r}")
            joint[0, self._index[agent]] = np.asarray(action, dtype=np.float32)
        batch = self._pool.step(joint)
        self.state_array = batch.state[0] if batch.state is not None else None
        episode = next((e for e in batch.episodes if not e["closed_by_autoreset"]), None)
        obs, rewards, terminations, truncations, infos = {}, {}, {}, {}, {}
        for agent in self.agents:
            i = self._index[agent]
            obs[agent] = batch.obs[0, i]
            rewards[agent] = float(batch.reward[0, i])
            truncated = bool(batch.truncated[0, i])
            terminal = bool(batch.terminated[0, i])
            gone = not batch.present[0, i] or episode is not None
            terminations[agent] = gone and not truncated
            truncations[agent] = truncated
            infos[agent] = {"terminal": terminal}
            if episode is not None:
                infos[agent]["episode"] = episode
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return obs, rewards, terminations, truncations, infos

    def close(self) -> None:
        close_quietly(getattr(self, "_pool", None), getattr(self, "_connection", None),
                      getattr(self, "_server", None))
        self._pool = self._connection = self._server = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

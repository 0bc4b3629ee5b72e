"""A PettingZoo ParallelEnv over one remote env."""

from __future__ import annotations

from typing import Any, Dict, Optional

import gymnasium
import numpy as np
from pettingzoo import ParallelEnv

from atcsim.connection import Connection
from atcsim.curve import CurveKeys
from atcsim.local_server import LocalServer
from atcsim.remote_pool import RemotePool, close_quietly, remake
from atcsim.render import sector_image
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
    ``get_state()`` / ``set_state(bytes)`` save and restore the env exactly.

    ``render_mode="rgb_array"``: ``render()`` returns a picture of the sector [512, 512, 3]
    (uint8) with each aircraft's track since the reset. An env pickles to its constructor's
    arguments and unpickles into a fresh connection to the same endpoint, or to a fresh private
    server where it had one; the episode in progress does not travel. ``curve``: the keys for
    a server that requires CURVE (atcsim.curve), by default from ATCSIM_CURVE_* where set.
    """

    metadata = {"name": "atcsim_v1", "render_modes": ["rgb_array"]}

    def __init__(self, config: ConfigLike, endpoint: Optional[str] = None, seed: int = 0,
                 timeout_s: float = 60.0, with_state: bool = False,
                 shared_memory: Optional[bool] = None, render_mode: Optional[str] = None,
                 curve: Optional[CurveKeys] = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; one of None, "
                             + ", ".join(repr(m) for m in self.metadata["render_modes"]))
        self._init_args = {"config": dict(config) if not isinstance(config, str) else config,
                           "endpoint": endpoint, "seed": seed, "timeout_s": timeout_s,
                           "with_state": with_state, "shared_memory": shared_memory,
                           "render_mode": render_mode, "curve": curve}
        self.render_mode = render_mode
        self._with_state = with_state
        self._tracks: list[np.ndarray] = []
        self._server = LocalServer() if endpoint is None else None
        self._connection = Connection(self._server.endpoint if self._server else endpoint,
                                      timeout_s=timeout_s, curve=False if self._server else curve)
        try:
            self._pool = RemotePool(self._connection, config, 1, base_seed=seed,
                                    with_state=with_state or render_mode is not None,
                                    shared_memory=shared_memory)
        except Exception:
            self.close()
            raise
        self.spec = self._pool.spec
        self.possible_agents = [f"aircraft_{i}" for i in range(self.spec.num_agents)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._no_action = self.spec.no_action()
        self._no_joint = np.tile(self._no_action, (1, self.spec.num_agents, 1))
        self._obs_space = self.spec.observation_space()
        self._act_space = self.spec.action_space()
        self.state_array: Optional[np.ndarray] = None  # [A, 4] when with_state

    # The same space object for every agent and call, as PettingZoo asks, without its
    # lru_cache idiom: a cache on the method would hold every env (and its private server)
    # that ever answered, until the interpreter exits.
    def observation_space(self, agent):
        return self._obs_space if agent in self._index else None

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
        self._keep_state(batch, reset=True)
        obs = dict(zip(self.possible_agents, batch.obs[0]))  # row views, made in one pass
        return obs, {a: {} for a in self.agents}

    def get_state(self) -> bytes:
        """The env's whole state as opaque bytes (a snapshot), for ``set_state`` here or in any
        env of the same config."""
        return self._pool.get_state()[0]

    def set_state(self, state: bytes):
        """Puts a snapshot into the env, which then steps as the one it came from, bit for bit;
        returns ``(observations, infos)`` of the agents still flying, as ``reset`` does, and
        sets ``agents`` to them (none once the snapshot's episode had ended). A snapshot of
        another config or version, or a damaged one, raises AtcsimError; nothing changes."""
        batch = self._pool.set_state([state])
        self.agents = [agent for agent, active in zip(self.possible_agents, batch.active[0])
                       if active]
        self._keep_state(batch, reset=True)
        rows = batch.obs[0]
        return ({agent: rows[self._index[agent]] for agent in self.agents},
                {agent: {} for agent in self.agents})

    def step(self, actions: Dict[str, Any]):
        index = self._index
        joint = self._no_joint.copy()
        if actions:
            try:
                rows = [index[agent] for agent in actions]
            except KeyError as unknown:
                raise KeyError(f"unknown agent {unknown.args[0]!r}") from None
            values = list(actions.values())
            try:
                stacked = np.asarray(values, dtype=np.float32)
            except (ValueError, TypeError):  # ragged: each agent's action on its own below
                stacked = None
            if stacked is not None and stacked.shape == (len(rows), joint.shape[2]):
                first = rows[0]
                if rows == list(range(first, first + len(rows))):  # every agent, in order
                    joint[0, first:first + len(rows)] = stacked  # a slice: 4x cheaper
                else:
                    joint[0, rows] = stacked
            else:  # whatever broadcasts into one agent's row, as numpy assigns it
                for row, value in zip(rows, values):
                    joint[0, row] = np.asarray(value, dtype=np.float32)
        batch = self._pool.step(joint)
        self._keep_state(batch, reset=False)
        episode = next((e for e in batch.episodes if not e["closed_by_autoreset"]), None)
        # Python lists and row views made once per step, not numpy scalars per agent.
        agents = self.agents
        slots = [index[agent] for agent in agents]
        obs_rows = list(batch.obs[0])
        reward = batch.reward[0].tolist()
        truncated = batch.truncated[0].tolist()
        terminal = batch.terminated[0].tolist()
        present = batch.present[0].tolist()
        ended = episode is not None
        obs = {agent: obs_rows[i] for agent, i in zip(agents, slots)}
        rewards = {agent: reward[i] for agent, i in zip(agents, slots)}
        truncations = {agent: truncated[i] for agent, i in zip(agents, slots)}
        terminations = {agent: (ended or not present[i]) and not truncated[i]
                        for agent, i in zip(agents, slots)}
        if ended:
            infos = {agent: {"terminal": terminal[i], "episode": episode}
                     for agent, i in zip(agents, slots)}
        else:
            infos = {agent: {"terminal": terminal[i]} for agent, i in zip(agents, slots)}
        self.agents = [agent for agent in agents
                       if not (terminations[agent] or truncations[agent])]
        return obs, rewards, terminations, truncations, infos

    def _keep_state(self, batch, reset: bool) -> None:
        if batch.state is None:
            return
        if self._with_state:
            self.state_array = batch.state[0]
        if self.render_mode is not None:
            if reset:
                self._tracks = []
            self._tracks.append(batch.state[0].copy())

    def render(self) -> Optional[np.ndarray]:
        """With render_mode "rgb_array", the sector now [512, 512, 3]; None without one."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called on an env made without a render_mode; "
                                  "make it with render_mode='rgb_array'")
            return None
        if not self._tracks:
            raise RuntimeError("render() before reset()")
        side = self.spec.params.get("scenario.sector_size_nm", 120.0)
        separation = self.spec.params.get("sim.separation_nm", 5.0)
        return sector_image(self._tracks, side, separation)

    def __reduce__(self):
        return (remake, (type(self), self._init_args))

    def close(self) -> None:
        close_quietly(getattr(self, "_pool", None), getattr(self, "_connection", None),
                      getattr(self, "_server", None))
        self._pool = self._connection = self._server = None

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

"""The batched path: many envs per request, numpy arrays shaped [envs, agents, ...]."""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple

import gymnasium
import numpy as np

from atcsim.connection import Connection
from atcsim.curve import CurveKeys
from atcsim.local_server import LocalServer
from atcsim.remote_pool import Batch, RemotePool, close_quietly, remake
from atcsim.spec import ConfigLike


class AtcsimVectorEnv:
    """``num_envs`` envs stepped together. Observations are [E, A, obs_dim], rewards,
    terminations and truncations [E, A]; ``info["active"]`` [E, A] marks the slots that hold a
    transition. Flags follow the env's termination mode exactly (global mode: an exit is not
    terminal). An env whose episode ended is reset by the next ``step`` (its action ignored,
    ``info["autoreset"][e]`` set); ``info["episodes"]`` lists metrics of episodes that ended.

    ``step_async``/``step_wait`` pipeline requests, and both take ``env_ids`` so a learner can
    step half its envs while it computes on the other half.

    ``shared_memory``: with a server on this machine (the private one, or a local endpoint),
    large replies are written into shared memory that this process maps and views them in,
    instead of travelling through the socket; None (the default) uses it where it works, True
    requires it, False keeps to the socket (``RemotePool``). Either way the arrays are the same,
    read-only views of the reply.

    ``curve``: the keys for a server that requires CURVE (atcsim.curve.CurveKeys); by default
    they come from the ATCSIM_CURVE_* environment variables where set.

    An env pickles to its constructor's arguments and unpickles into a fresh connection to the
    same endpoint, or to a fresh private server where it had one; its episodes do not travel.
    """

    def __init__(self, config: ConfigLike, num_envs: int, endpoint: Optional[str] = None,
                 seed: int = 0, seeds: Optional[Sequence[int]] = None, threads: int = 1,
                 timeout_s: float = 60.0, with_state: bool = False,
                 shared_memory: Optional[bool] = None, curve: Optional[CurveKeys] = None):
        self._init_args = {"config": dict(config) if not isinstance(config, str) else config,
                           "num_envs": num_envs, "endpoint": endpoint, "seed": seed,
                           "seeds": None if seeds is None else list(seeds), "threads": threads,
                           "timeout_s": timeout_s, "with_state": with_state,
                           "shared_memory": shared_memory, "curve": curve}
        self._server = LocalServer(threads=threads) if endpoint is None else None
        self._connection = Connection(self._server.endpoint if self._server else endpoint,
                                      timeout_s=timeout_s, curve=False if self._server else curve)
        try:
            self._pool = RemotePool(self._connection, config, num_envs, seeds=seeds,
                                    base_seed=seed, with_state=with_state,
                                    shared_memory=shared_memory)
        except Exception:
            self.close()
            raise
        self.num_envs = num_envs
        self.spec = self._pool.spec
        self.num_agents = self.spec.num_agents
        self.single_observation_space = self.spec.observation_space()
        self.single_action_space = self.spec.action_space()
        a, d, k = self.num_agents, self.spec.obs_dim, self.spec.action_dim
        self.observation_space = gymnasium.spaces.Box(
            np.broadcast_to(self.single_observation_space.low, (num_envs, a, d)),
            np.broadcast_to(self.single_observation_space.high, (num_envs, a, d)),
            dtype=np.float32)
        self.action_space = gymnasium.spaces.Box(self.spec.action_low, self.spec.action_high,
                                                 (num_envs, a, k), dtype=np.float32)
        self._in_flight: list[int] = []
        self.last_batch: Optional[Batch] = None

    def no_action(self, num_envs: Optional[int] = None) -> np.ndarray:
        """A joint action [E, A, action_dim] that executes nothing."""
        return np.tile(self.spec.no_action(), (num_envs or self.num_envs, self.num_agents, 1))

    def policy_actions(self, policy: str, env_ids: Optional[Sequence[int]] = None) -> np.ndarray:
        """The joint actions [E, A, action_dim] a server-side policy ("mvp": the Modified
        Voltage Potential resolver) takes now in ``env_ids`` (None: every env)."""
        return self._pool.policy_actions(policy, env_ids)

    @staticmethod
    def _info(batch: Batch) -> Dict[str, Any]:
        return {"active": batch.active, "present": batch.present, "autoreset": batch.autoreset,
                "env_ids": batch.env_ids, "episodes": batch.episodes, "state": batch.state}

    def reset(self, seed: Optional[int | Sequence[int]] = None,
              options: Optional[Dict[str, Any]] = None) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Resets every env (or options["env_ids"]). ``seed``: one int (env e gets seed + e) or
        a sequence; ``options={"scenario_set": "test", "scenario_indices": [...]}`` plays fixed
        scenarios."""
        options = dict(options or {})
        env_ids = options.pop("env_ids", None)
        count = len(env_ids) if env_ids is not None else self.num_envs
        kwargs: Dict[str, Any] = {"env_ids": env_ids}
        if "scenario_set" in options:
            kwargs["scenario_set"] = options["scenario_set"]
            kwargs["scenario_indices"] = options["scenario_indices"]
        elif seed is not None:
            kwargs["seeds"] = ([int(seed) + e for e in range(count)] if np.isscalar(seed)
                               else list(seed))
        batch = self._pool.reset(**kwargs)
        self.last_batch = batch
        return batch.obs, self._info(batch)

    def get_state(self, env_ids: Optional[Sequence[int]] = None) -> List[bytes]:
        """Snapshots of every env (or ``env_ids``): opaque bytes, one per env, holding its whole
        state (simulation, episode counters, pending turns, the seed of its next episode).
        Planning and counterfactual evaluation save them and put them back with ``set_state``,
        here or in any env of the same config."""
        return self._pool.get_state(env_ids)

    def set_state(self, states: Sequence[bytes], env_ids: Optional[Sequence[int]] = None
                  ) -> Tuple[np.ndarray, Dict[str, Any]]:
        """Puts snapshots into every env (or ``env_ids``), one each; those envs then step as the
        ones the snapshots came from, bit for bit. Returns ``(obs, info)`` as ``reset`` does:
        the observations the snapshots' last step left, ``info["active"]`` for the aircraft
        still flying in an episode still running. A snapshot of another config or format
        version, or a damaged one, raises AtcsimError naming ``states[b]``; no env changes."""
        batch = self._pool.set_state(states, env_ids)
        self.last_batch = batch
        return batch.obs, self._info(batch)

    def step_async(self, actions: np.ndarray, env_ids: Optional[Sequence[int]] = None) -> int:
        """Sends a step for ``env_ids`` (default all) without waiting; returns a handle."""
        handle = self._pool.step_async(actions, env_ids)
        self._in_flight.append(handle)
        return handle

    def step_wait(self, handle: Optional[int] = None):
        """Waits for a step sent with ``step_async`` (default: the oldest in flight)."""
        if handle is None:
            if not self._in_flight:
                raise RuntimeError("step_wait without a step in flight")
            handle = self._in_flight[0]
        self._in_flight.remove(handle)
        batch = self._pool.wait(handle)
        self.last_batch = batch
        return batch.obs, batch.reward, batch.terminated, batch.truncated, self._info(batch)

    def step(self, actions: np.ndarray, env_ids: Optional[Sequence[int]] = None):
        """Steps and waits: (obs, rewards, terminated, truncated, info)."""
        # Not through step_async/step_wait: a request sent and awaited here needs no handle.
        batch = self._pool.step(actions, env_ids)
        self.last_batch = batch
        return batch.obs, batch.reward, batch.terminated, batch.truncated, self._info(batch)

    def __reduce__(self):
        return (remake, (type(self), self._init_args))

    def close(self) -> None:
        close_quietly(getattr(self, "_pool", None), getattr(self, "_connection", None),
                      getattr(self, "_server", None))
        self._pool = self._connection = self._server = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass

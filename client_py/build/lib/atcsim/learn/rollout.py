"""Playing fixed scenarios with a policy through a vector env (validation, test evaluation)."""

from __future__ import annotations

from typing import Callable, Dict, List, Optional, Sequence, Union

import numpy as np

# A learned policy (raw observations of active agents -> their actions), the name of a policy the
# server runs ("mvp"), or None for no action.
PolicyFn = Optional[Union[Callable[[np.ndarray], np.ndarray], str]]


def run_scenarios(venv, policy: PolicyFn, scenario_set: str, indices: Sequence[int],
                  on_step: Optional[Callable] = None,
                  on_reset: Optional[Callable] = None) -> List[Dict]:
    """Plays scenarios ``indices`` of ``scenario_set`` to the end, ``venv.num_envs`` at a time,
    with ``policy`` (raw observations of active agents [n, obs_dim] -> actions [n, action_dim];
    or a server-side policy's name, e.g. "mvp") or no action when ``policy`` is None. Returns
    each episode's metrics, in ``indices`` order,
    with ``scenario_index`` added. ``on_reset(env_ids, obs, info)`` and
    ``on_step(env_ids, obs, actions, info)`` see every reset and step."""
    results: Dict[int, Dict] = {}
    indices = list(indices)
    for start in range(0, len(indices), venv.num_envs):
        chunk = indices[start:start + venv.num_envs]
        ids = list(range(len(chunk)))
        obs, info = venv.reset(options={"env_ids": ids, "scenario_set": scenario_set,
                                        "scenario_indices": chunk})
        if on_reset is not None:
            on_reset(ids, obs, info)
        active = info["active"]
        live = list(ids)
        while live:
            if isinstance(policy, str):
                actions = venv.policy_actions(policy, env_ids=live)
            else:
                actions = venv.no_action(len(live))
                if policy is not None and active.any():
                    actions[active] = policy(obs[active])
            obs, _, _, _, info = venv.step(actions, env_ids=live)
            if on_step is not None:
                on_step(live, obs, actions, info)
            finished = set()
            for e in info["episodes"]:
                if not e["closed_by_autoreset"]:
                    e = dict(e, scenario_index=chunk[e["env_id"]])
                    results[start + e["env_id"]] = e
                    finished.add(e["env_id"])
            keep = [k for k, env_id in enumerate(live) if env_id not in finished]
            live = [live[k] for k in keep]
            obs, active = obs[keep], info["present"][keep]
    return [results[k] for k in range(len(indices))]


def summarize(episodes: List[Dict]) -> Dict[str, float]:
    """Means and standard deviations of the paper's metrics over episodes."""
    def stats(values):
        a = np.asarray(values, np.float64)
        return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else 0.0

    out = {"episodes": len(episodes)}
    for name, values in (
            ("intrusions", [e["intrusions"] for e in episodes]),
            ("actions_per_aircraft", [e["actions"] / e["num_aircraft"] for e in episodes]),
            ("distance_overhead", [e["distance_overhead"] for e in episodes]),
            ("reward", [e["episode_return"] for e in episodes]),
            ("exited", [e["aircraft_exited"] / e["num_aircraft"] for e in episodes])):
        out[name], out[name + "_std"] = stats(values)
    return out

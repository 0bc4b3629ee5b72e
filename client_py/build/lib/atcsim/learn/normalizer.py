"""Observation normalisation (paper §2.2): continuous features to mean 0 / std 1 with statistics
from no-action roll-outs; flags stay 0/1. The statistics are saved with the model."""

from __future__ import annotations

import numpy as np

from atcsim.spec import EnvSpec


class ObsNormalizer:
    """(x - mean) / std on continuous features; identity on flags."""

    def __init__(self, mean: np.ndarray, std: np.ndarray):
        self.mean = np.asarray(mean, np.float32)
        self.std = np.asarray(std, np.float32)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return (obs - self.mean) / self.std

    @staticmethod
    def fit(samples: np.ndarray, flags: np.ndarray) -> "ObsNormalizer":
        """Statistics of observation samples [n, obs_dim]. Neighbour features are only counted
        where the neighbour is present (a missing neighbour's zeros are not data), and a
        feature with no spread keeps std 1."""
        mean = np.zeros(samples.shape[1], np.float64)
        std = np.ones(samples.shape[1], np.float64)
        for f in range(samples.shape[1]):
            if flags[f]:
                continue
            column = samples[:, f]
            group = _presence_column(f, flags)
            if group is not None:
                column = column[samples[:, group] > 0.5]
            if column.size:
                mean[f] = column.mean()
                s = column.std()
                std[f] = s if s > 1e-6 else 1.0
        return ObsNormalizer(mean, std)

    @staticmethod
    def from_rollouts(venv, spec: EnvSpec, episodes: int) -> "ObsNormalizer":
        """No-action roll-outs on the first ``episodes`` train scenarios."""
        samples = []
        done = 0
        while done < episodes:
            count = min(venv.num_envs, episodes - done)
            ids = list(range(count))
            obs, info = venv.reset(options={"env_ids": ids, "scenario_set": "train",
                                            "scenario_indices": list(range(done, done + count))})
            live = set(ids)
            samples.append(obs[info["active"]])
            while live:
                ids = sorted(live)
                obs, _, _, _, info = venv.step(venv.no_action(len(ids)), env_ids=ids)
                samples.append(obs[info["active"]])
                for e in info["episodes"]:
                    if not e["closed_by_autoreset"]:
                        live.discard(e["env_id"])
            done += count
        return ObsNormalizer.fit(np.concatenate(samples), spec.flag_mask)

    def state_dict(self) -> dict:
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @staticmethod
    def from_state_dict(state: dict) -> "ObsNormalizer":
        return ObsNormalizer(np.array(state["mean"]), np.array(state["std"]))


def _presence_column(feature: int, flags: np.ndarray):
    """The index of the flag that governs a feature: the nearest flag before it, if any."""
    for f in range(feature - 1, -1, -1):
        if flags[f]:
            return f
    return None

"""Saved models: the actor plus the normaliser and env config it was trained with."""

from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np
import torch

from atcsim.learn.normalizer import ObsNormalizer
from atcsim.learn.sac import Actor, SACConfig


class Policy:
    """Maps raw observations [n, obs_dim] to actions [n, action_dim] (deterministic by default)."""

    def __init__(self, actor: Actor, normalizer: ObsNormalizer, env_config: Dict[str, Any]):
        self.actor = actor.eval()
        self.normalizer = normalizer
        self.env_config = env_config

    def env_config_any_size(self) -> Dict[str, Any]:
        """The training env config without its aircraft count, to evaluate on other sizes."""
        return {k: v for k, v in self.env_config.items() if k != "num_aircraft"}

    @torch.no_grad()
    def __call__(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        if len(obs) == 0:
            return np.zeros((0, self.actor.act_dim), np.float32)
        x = torch.as_tensor(self.normalizer(obs).astype(np.float32))
        action, _ = self.actor(x, deterministic)
        return action.numpy()

    def save(self, path: str, extra: Optional[Dict[str, Any]] = None) -> None:
        torch.save({"actor": self.actor.state_dict(), "obs_dim": self.normalizer.mean.size,
                    "act_dim": self.actor.act_dim, "hidden": self.actor.net[0].out_features,
                    "layers": sum(isinstance(m, torch.nn.ReLU) for m in self.actor.net),
                    "normalizer": self.normalizer.state_dict(), "env_config": self.env_config,
                    "extra": extra or {}}, path)

    @staticmethod
    def load(path: str) -> "Policy":
        s = torch.load(path, weights_only=False)
        actor = Actor(s["obs_dim"], s["act_dim"], s["hidden"], s["layers"])
        actor.load_state_dict(s["actor"])
        return Policy(actor, ObsNormalizer.from_state_dict(s["normalizer"]), s["env_config"])

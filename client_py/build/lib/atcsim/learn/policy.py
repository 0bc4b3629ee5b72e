"""Saved models: the actor plus the normaliser and env config it was trained with."""

from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np
import torch

from atcsim.learn.normalizer import ObsNormalizer
from atcsim.learn.sac import Actor

# Written into every saved model, so that a file of another kind is refused by name.
MODEL_FORMAT = "atcsim.policy.torch/1"


class Policy:
    """Maps raw observations [n, obs_dim] to actions [n, action_dim] (deterministic by default)."""

    def __init__(self, actor: Actor, normalizer: ObsNormalizer, env_config: Dict[str, Any]):
        self.actor = actor.eval()
        self.normalizer = normalizer
        self.env_config = env_config

    @property
    def obs_dim(self) -> int:
        return int(self.normalizer.mean.size)

    def env_config_any_size(self) -> Dict[str, Any]:
        """The training env config without its aircraft count, to evaluate on other sizes."""
        return {k: v for k, v in self.env_config.items() if k != "num_aircraft"}

    def check_env(self, env_name: str, obs_dim: int, action_dim: int) -> None:
        """Raises ValueError naming what differs when this model cannot act in an env
        (another env, or another observation or action size)."""
        trained = self.env_config.get("env")
        if trained != env_name:
            raise ValueError(f"the model was trained on env {trained}, not {env_name}")
        if obs_dim != self.obs_dim:
            raise ValueError(f"the model takes observations of size {self.obs_dim} (N = "
                             f"{self.env_config.get('num_neighbours')}); this env's have "
                             f"size {obs_dim}")
        if action_dim != self.actor.act_dim:
            raise ValueError(f"the model gives actions of size {self.actor.act_dim}; this env "
                             f"takes {action_dim}")

    @torch.no_grad()
    def __call__(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        if len(obs) == 0:
            return np.zeros((0, self.actor.act_dim), np.float32)
        x = torch.as_tensor(self.normalizer(obs).astype(np.float32))
        action, _ = self.actor(x, deterministic)
        return action.numpy()

    def save(self, path: str, extra: Optional[Dict[str, Any]] = None) -> None:
        torch.save({"format": MODEL_FORMAT, "actor": self.actor.state_dict(),
                    "obs_dim": self.obs_dim, "act_dim": self.actor.act_dim,
                    "hidden": self.actor.net[0].out_features,
                    "layers": sum(isinstance(m, torch.nn.ReLU) for m in self.actor.net),
                    "normalizer": self.normalizer.state_dict(), "env_config": self.env_config,
                    "extra": extra or {}}, path)

    @staticmethod
    def load(path: str) -> "Policy":
        """Loads a model saved by ``save``; any other file is refused saying what it is."""
        try:
            s = torch.load(path, weights_only=False)
        except FileNotFoundError:
            raise
        except Exception as e:
            raise ValueError(f"{path} is not an atcsim model: torch cannot read it "
                             f"({type(e).__name__}: {e})") from None
        if not isinstance(s, dict):
            raise ValueError(f"{path} is not an atcsim model: it holds a {type(s).__name__}")
        if "sac" in s and "state" in s:
            raise ValueError(f"{path} is a training checkpoint, not a model: evaluate "
                             "best/model_*.pt or final.pt of the run")
        if s.get("format", MODEL_FORMAT) != MODEL_FORMAT:
            raise ValueError(f"{path} is a model of format {s['format']!r}; this atcsim "
                             f"reads {MODEL_FORMAT!r}")
        missing = [k for k in ("actor", "obs_dim", "act_dim", "hidden", "layers", "normalizer",
                               "env_config") if k not in s]
        if missing:
            raise ValueError(f"{path} is not an atcsim model: it lacks {', '.join(missing)}")
        actor = Actor(s["obs_dim"], s["act_dim"], s["hidden"], s["layers"])
        actor.load_state_dict(s["actor"])
        return Policy(actor, ObsNormalizer.from_state_dict(s["normalizer"]), s["env_config"])

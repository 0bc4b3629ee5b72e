"""Env configs and specs: dict <-> wire messages, and gymnasium spaces from a spec."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Union

import gymnasium
import numpy as np

from atcsim._proto import pb

ConfigLike = Union[str, Mapping[str, Any]]


def config_to_proto(config: ConfigLike) -> "pb.EnvConfig":
    """Builds a wire EnvConfig from an env name or a dict such as
    ``{"env": "SA", "num_aircraft": 15, "num_neighbours": 4, "termination": "individual",
    "reward.drift": -0.1}``: keys other than the four named ones are numeric config fields."""
    if isinstance(config, str):
        config = {"env": config}
    config = dict(config)
    if "env" not in config:
        raise ValueError("config needs an 'env' key: one of SA, PA, PL5, PL20, RE")
    out = pb.EnvConfig(env=str(config.pop("env")))
    if "num_aircraft" in config:
        out.num_aircraft = int(config.pop("num_aircraft"))
    if "num_neighbours" in config:
        out.num_neighbours = int(config.pop("num_neighbours"))
    if "termination" in config:
        out.termination = str(config.pop("termination"))
    for name, value in config.items():
        out.params[name] = float(value)
    return out


@dataclass(frozen=True)
class Feature:
    """One observation feature and the range [low, high] its values lie in."""
    name: str
    unit: str
    is_flag: bool
    low: float
    high: float


@dataclass(frozen=True)
class EnvSpec:
    """What an env's agents observe and do, as the server declared it at make."""
    env: str
    num_agents: int
    obs_dim: int
    features: List[Feature]
    action_dim: int
    action_names: List[str]
    action_low: float
    action_high: float
    max_steps: int
    step_s: float
    termination: str
    params: Dict[str, float] = field(default_factory=dict)

    @staticmethod
    def from_proto(spec: "pb.EnvSpec") -> "EnvSpec":
        return EnvSpec(
            env=spec.env, num_agents=spec.num_agents, obs_dim=spec.obs_dim,
            features=[Feature(f.name, f.unit, f.is_flag, f.low, f.high)
                      for f in spec.obs_features],
            action_dim=spec.action_dim, action_names=list(spec.action_names),
            action_low=spec.action_low, action_high=spec.action_high,
            max_steps=spec.max_steps, step_s=spec.step_s, termination=spec.termination,
            params=dict(spec.resolved_params))

    @property
    def flag_mask(self) -> np.ndarray:
        """True for the features that are 0/1 flags (kept as they are by normalisation)."""
        return np.array([f.is_flag for f in self.features], dtype=bool)

    def observation_space(self) -> gymnasium.spaces.Box:
        """One agent's observation, each feature in the range the server declared."""
        low = np.array([f.low for f in self.features], dtype=np.float32)
        high = np.array([f.high for f in self.features], dtype=np.float32)
        return gymnasium.spaces.Box(low, high, dtype=np.float32)

    def action_space(self) -> gymnasium.spaces.Box:
        """One agent's action, each component in [action_low, action_high]."""
        return gymnasium.spaces.Box(self.action_low, self.action_high, (self.action_dim,),
                                    dtype=np.float32)

    def no_action(self) -> np.ndarray:
        """The action that executes nothing: priority -1 (SA) and turn 0."""
        a = np.zeros(self.action_dim, dtype=np.float32)
        if self.action_names and self.action_names[0] == "priority":
            a[0] = -1.0
        return a

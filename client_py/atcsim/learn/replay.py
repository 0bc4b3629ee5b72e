"""A fixed-size ring buffer of per-agent transitions (o, a, r, o', terminal, demonstrated)."""

from __future__ import annotations

import numpy as np


class ReplayBuffer:
    """Holds up to ``capacity`` transitions in preallocated arrays; pages are only touched as
    they fill, so a 1,000,000 capacity costs memory in proportion to use."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int):
        self.capacity = int(capacity)
        self.obs = np.empty((self.capacity, obs_dim), np.float32)
        self.act = np.empty((self.capacity, act_dim), np.float32)
        self.rew = np.empty(self.capacity, np.float32)
        self.next_obs = np.empty((self.capacity, obs_dim), np.float32)
        self.done = np.empty(self.capacity, np.float32)
        self.demo = np.empty(self.capacity, np.float32)
        self.size = 0
        self.pos = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs, act, rew, next_obs, done, demo: bool = False) -> None:
        """Appends a batch of transitions (first axis = transitions); ``demo`` marks them as
        demonstrations."""
        n = len(rew)
        if n == 0:
            return
        if n > self.capacity:
            obs, act, rew, next_obs, done = (x[-self.capacity:] for x in (obs, act, rew, next_obs,
                                                                         done))
            n = self.capacity
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx] = obs
        self.act[idx] = act
        self.rew[idx] = rew
        self.next_obs[idx] = next_obs
        self.done[idx] = done
        self.demo[idx] = float(demo)
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator):
        """A uniform mini-batch (with replacement): obs, act, rew, next_obs, done, demo."""
        idx = rng.integers(0, self.size, batch_size)
        return (self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx], self.done[idx],
                self.demo[idx])

    def state_dict(self) -> dict:
        """The filled part, for checkpoints."""
        return {"obs": self.obs[:self.size].copy(), "act": self.act[:self.size].copy(),
                "rew": self.rew[:self.size].copy(), "next_obs": self.next_obs[:self.size].copy(),
                "done": self.done[:self.size].copy(), "demo": self.demo[:self.size].copy(),
                "pos": self.pos}

    def load_state_dict(self, state: dict) -> None:
        n = len(state["rew"])
        for name in ("obs", "act", "rew", "next_obs", "done"):
            getattr(self, name)[:n] = state[name]
        self.demo[:n] = state.get("demo", 0.0)  # checkpoints from before demonstrations
        self.size = n
        self.pos = int(state["pos"])

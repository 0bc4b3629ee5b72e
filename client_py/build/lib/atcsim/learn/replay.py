"""A fixed-size ring buffer of per-agent transitions (o, a, r, o', terminal, labelled, label):
``labelled`` is 1 where a demonstrator's action at o is known, and ``label`` is that action."""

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
        self.label = np.empty((self.capacity, act_dim), np.float32)
        self.size = 0
        self.pos = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs, act, rew, next_obs, done, demo: bool = False, label=None) -> None:
        """Appends a batch of transitions (first axis = transitions). ``demo`` marks them as
        demonstrations, labelled with their own actions; ``label`` labels the learner's own
        transitions with the demonstrator's actions at the same states."""
        n = len(rew)
        if n == 0:
            return
        labelled = demo or label is not None
        label = act if label is None else label
        if n > self.capacity:
            obs, act, rew, next_obs, done, label = (
                x[-self.capacity:] for x in (obs, act, rew, next_obs, done, label))
            n = self.capacity
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx] = obs
        self.act[idx] = act
        self.rew[idx] = rew
        self.next_obs[idx] = next_obs
        self.done[idx] = done
        self.demo[idx] = float(labelled)
        self.label[idx] = label
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator):
        """A uniform mini-batch (with replacement): obs, act, rew, next_obs, done, labelled,
        label."""
        idx = rng.integers(0, self.size, batch_size)
        return (self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx], self.done[idx],
                self.demo[idx], self.label[idx])

    def state_dict(self) -> dict:
        """The filled part, for checkpoints."""
        return {"obs": self.obs[:self.size].copy(), "act": self.act[:self.size].copy(),
                "rew": self.rew[:self.size].copy(), "next_obs": self.next_obs[:self.size].copy(),
                "done": self.done[:self.size].copy(), "demo": self.demo[:self.size].copy(),
                "label": self.label[:self.size].copy(), "pos": self.pos}

    def load_state_dict(self, state: dict) -> None:
        n = len(state["rew"])
        for name in ("obs", "act", "rew", "next_obs", "done"):
            getattr(self, name)[:n] = state[name]
        self.demo[:n] = state.get("demo", 0.0)  # checkpoints from before demonstrations
        # Before labels, a labelled transition was a demonstration, labelled by its action.
        self.label[:n] = state["label"] if "label" in state else state["act"]
        self.size = n
        self.pos = int(state["pos"])

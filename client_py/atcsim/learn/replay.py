"""A fixed-size ring buffer of per-agent transitions (o, a, r, o', terminal, labelled, label,
discount): ``labelled`` is 1 where a demonstrator's action at o is known, ``label`` is that
action, and ``discount`` is γ^k for a return over k steps (NStepReturns)."""

from __future__ import annotations

import numpy as np
import torch


class ReplayBuffer:
    """Holds up to ``capacity`` transitions in preallocated arrays; pages are only touched as
    they fill, so a 1,000,000 capacity costs memory in proportion to use. ``gamma`` is the
    discount of a one-step transition, the default of ``add``."""

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, gamma: float = 0.99):
        self.capacity = int(capacity)
        self.gamma = gamma
        self.obs = np.empty((self.capacity, obs_dim), np.float32)
        self.act = np.empty((self.capacity, act_dim), np.float32)
        self.rew = np.empty(self.capacity, np.float32)
        self.next_obs = np.empty((self.capacity, obs_dim), np.float32)
        self.done = np.empty(self.capacity, np.float32)
        self.demo = np.empty(self.capacity, np.float32)
        self.label = np.empty((self.capacity, act_dim), np.float32)
        self.discount = np.empty(self.capacity, np.float32)
        self.size = 0
        self.pos = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs, act, rew, next_obs, done, demo=False, label=None,
            discount=None) -> None:
        """Appends a batch of transitions (first axis = transitions). ``demo`` (one flag, or one
        per transition) marks those labelled with a demonstrator's action: ``label``, or their
        own action where no label is given (a demonstration). ``discount`` (default gamma) is
        each transition's γ^k."""
        n = len(rew)
        if n == 0:
            return
        labelled = np.broadcast_to(np.asarray(demo, np.float32), n)
        label = act if label is None else label
        discount = np.broadcast_to(np.float32(self.gamma if discount is None else discount), n)
        if n > self.capacity:
            obs, act, rew, next_obs, done, label, labelled, discount = (
                x[-self.capacity:]
                for x in (obs, act, rew, next_obs, done, label, labelled, discount))
            n = self.capacity
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx] = obs
        self.act[idx] = act
        self.rew[idx] = rew
        self.next_obs[idx] = next_obs
        self.done[idx] = done
        self.demo[idx] = labelled
        self.label[idx] = label
        self.discount[idx] = discount
        self.pos = (self.pos + n) % self.capacity
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, rng: np.random.Generator):
        """A uniform mini-batch (with replacement): obs, act, rew, next_obs, done, labelled,
        label, discount."""
        idx = rng.integers(0, self.size, batch_size)
        return (self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx], self.done[idx],
                self.demo[idx], self.label[idx], self.discount[idx])

    def state_dict(self) -> dict:
        """The filled part, for checkpoints: tensors that share the buffer's memory, which
        torch.save writes as raw storage where numpy arrays would be copied and pickled. Save
        them before the buffer changes."""
        names = ("obs", "act", "rew", "next_obs", "done", "demo", "label", "discount")
        state = {k: torch.from_numpy(getattr(self, k)[:self.size]) for k in names}
        state["pos"] = self.pos
        return state

    def load_state_dict(self, state: dict) -> None:
        """From state_dict's tensors, or the numpy arrays of older checkpoints."""
        state = {k: v.numpy() if isinstance(v, torch.Tensor) else v for k, v in state.items()}
        n = len(state["rew"])
        for name in ("obs", "act", "rew", "next_obs", "done"):
            getattr(self, name)[:n] = state[name]
        self.demo[:n] = state.get("demo", 0.0)  # checkpoints from before demonstrations
        # Before labels, a labelled transition was a demonstration, labelled by its action.
        self.label[:n] = state["label"] if "label" in state else state["act"]
        self.discount[:n] = state.get("discount", self.gamma)  # before n-step returns
        self.size = n
        self.pos = int(state["pos"])


class NStepReturns:
    """Turns the steps of many slots [E, A] into n-step transitions (o_t, a_t,
    Σ_{k<j} γ^k r_{t+k}, o_{t+j}, terminal, γ^j) with j = n, or fewer where the slot's aircraft
    ends first (terminated, truncated or gone), so a reward reaches the critic's target n steps
    back in one update. With n = 1 each step is its own transition, as the paper's."""

    def __init__(self, n: int, gamma: float, slots: tuple, obs_dim: int, act_dim: int):
        if n < 1:
            raise ValueError(f"n_step must be >= 1, got {n}")
        self.n, self.gamma = n, gamma
        shape = (n, *slots)
        self.obs = np.zeros(shape + (obs_dim,), np.float32)
        self.act = np.zeros(shape + (act_dim,), np.float32)
        self.label = np.zeros(shape + (act_dim,), np.float32)
        self.labelled = np.zeros(shape, bool)
        self.ret = np.zeros(shape, np.float32)
        self.age = np.zeros(shape, np.int64)
        self.open = np.zeros(shape, bool)
        self.steps = 0

    def push(self, obs, act, rew, next_obs, terminated, valid, ends, labelled, label):
        """One step of every slot: ``valid`` marks the slots that hold a transition, ``ends``
        those whose aircraft's trajectory ends with this step. Returns the transitions it
        completes, first axis = transitions: obs, act, rew, next_obs, done, discount,
        labelled, label."""
        i = self.steps % self.n  # the oldest entry: completed at the latest on the last push
        self.steps += 1
        self.obs[i], self.act[i], self.label[i] = obs, act, label
        self.labelled[i], self.ret[i], self.age[i], self.open[i] = labelled, 0, 0, valid
        weight = np.power(np.float32(self.gamma), self.age).astype(np.float32)
        self.ret += np.where(self.open, weight * rew, np.float32(0))
        self.age += self.open
        complete = self.open & (ends | (self.age >= self.n))
        k, e, a = np.nonzero(complete)
        self.open[complete] = False
        discount = np.power(np.float32(self.gamma), self.age[k, e, a]).astype(np.float32)
        return (self.obs[k, e, a], self.act[k, e, a], self.ret[k, e, a], next_obs[e, a],
                terminated[e, a].astype(np.float32), discount, self.labelled[k, e, a],
                self.label[k, e, a])

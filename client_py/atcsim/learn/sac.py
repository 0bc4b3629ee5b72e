"""Soft actor-critic with automatic entropy tuning (Haarnoja et al. 2018), one policy shared by
all agents. Defaults are the paper's (§2.3)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Dict

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F


@dataclass
class SACConfig:
    hidden: int = 256            # width of each hidden layer
    layers: int = 3              # hidden layers, ReLU
    lr: float = 5e-4             # AdamW, actor, critics and temperature
    gamma: float = 0.99
    tau: float = 0.005           # soft target update
    batch_size: int = 256
    buffer_size: int = 1_000_000
    random_steps: int = 100      # env steps with uniform random actions before the policy acts
    update_every: int = 2        # one update per this many env steps
    init_alpha: float = 1.0
    target_entropy_scale: float = 1.0  # target entropy = -scale * action_dim


def mlp(inputs: int, outputs: int, hidden: int, layers: int) -> nn.Sequential:
    dims = [inputs] + [hidden] * layers
    mods = []
    for a, b in zip(dims[:-1], dims[1:]):
        mods += [nn.Linear(a, b), nn.ReLU()]
    mods.append(nn.Linear(dims[-1], outputs))
    return nn.Sequential(*mods)


class Actor(nn.Module):
    """A tanh-squashed Gaussian policy."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int, layers: int):
        super().__init__()
        self.net = mlp(obs_dim, 2 * act_dim, hidden, layers)
        self.act_dim = act_dim

    def forward(self, obs: torch.Tensor, deterministic: bool = False):
        mean, log_std = self.net(obs).split(self.act_dim, dim=-1)
        if deterministic:
            return torch.tanh(mean), None
        log_std = log_std.clamp(-20, 2)
        normal = torch.distributions.Normal(mean, log_std.exp())
        u = normal.rsample()
        action = torch.tanh(u)
        # Change of variables for tanh, in the numerically stable form.
        log_prob = normal.log_prob(u).sum(-1) - (2 * (np.log(2) - u - F.softplus(-2 * u))).sum(-1)
        return action, log_prob


class SAC:
    """Actor, twin critics with targets, and a learned temperature."""

    def __init__(self, obs_dim: int, act_dim: int, config: SACConfig, seed: int = 0):
        torch.manual_seed(seed)
        self.config = config
        self.obs_dim, self.act_dim = obs_dim, act_dim
        c = config
        self.actor = Actor(obs_dim, act_dim, c.hidden, c.layers)
        self.q1 = mlp(obs_dim + act_dim, 1, c.hidden, c.layers)
        self.q2 = mlp(obs_dim + act_dim, 1, c.hidden, c.layers)
        self.q1_target = mlp(obs_dim + act_dim, 1, c.hidden, c.layers)
        self.q2_target = mlp(obs_dim + act_dim, 1, c.hidden, c.layers)
        self.q1_target.load_state_dict(self.q1.state_dict())
        self.q2_target.load_state_dict(self.q2.state_dict())
        for p in list(self.q1_target.parameters()) + list(self.q2_target.parameters()):
            p.requires_grad_(False)
        self.log_alpha = torch.tensor(np.log(c.init_alpha), dtype=torch.float32,
                                      requires_grad=True)
        self.target_entropy = -c.target_entropy_scale * act_dim
        self.actor_opt = torch.optim.AdamW(self.actor.parameters(), lr=c.lr)
        self.critic_opt = torch.optim.AdamW(list(self.q1.parameters()) +
                                            list(self.q2.parameters()), lr=c.lr)
        self.alpha_opt = torch.optim.AdamW([self.log_alpha], lr=c.lr)
        self.updates = 0

    @property
    def alpha(self) -> float:
        return self.log_alpha.exp().item()

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Actions for a batch of (normalised) observations [n, obs_dim]."""
        if len(obs) == 0:
            return np.zeros((0, self.act_dim), np.float32)
        action, _ = self.actor(torch.as_tensor(obs), deterministic)
        return action.numpy().astype(np.float32)

    def update(self, obs, act, rew, next_obs, done) -> Dict[str, float]:
        """One gradient step on a mini-batch; returns the losses."""
        obs, act, next_obs = (torch.as_tensor(x) for x in (obs, act, next_obs))
        rew, done = torch.as_tensor(rew), torch.as_tensor(done)
        alpha = self.log_alpha.exp().detach()
        c = self.config
        with torch.no_grad():
            next_act, next_logp = self.actor(next_obs)
            x = torch.cat([next_obs, next_act], -1)
            q_next = torch.min(self.q1_target(x), self.q2_target(x)).squeeze(-1)
            target = rew + c.gamma * (1 - done) * (q_next - alpha * next_logp)
        x = torch.cat([obs, act], -1)
        critic_loss = F.mse_loss(self.q1(x).squeeze(-1), target) + \
            F.mse_loss(self.q2(x).squeeze(-1), target)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        new_act, logp = self.actor(obs)
        x = torch.cat([obs, new_act], -1)
        q = torch.min(self.q1(x), self.q2(x)).squeeze(-1)
        actor_loss = (alpha * logp - q).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()

        alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()

        with torch.no_grad():
            for net, target_net in ((self.q1, self.q1_target), (self.q2, self.q2_target)):
                for p, tp in zip(net.parameters(), target_net.parameters()):
                    tp.mul_(1 - c.tau).add_(p, alpha=c.tau)
        self.updates += 1
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss.item(),
                "alpha": alpha.item()}

    def state_dict(self) -> dict:
        return {"config": asdict(self.config), "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                "actor": self.actor.state_dict(), "q1": self.q1.state_dict(),
                "q2": self.q2.state_dict(), "q1_target": self.q1_target.state_dict(),
                "q2_target": self.q2_target.state_dict(), "log_alpha": self.log_alpha.detach(),
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "alpha_opt": self.alpha_opt.state_dict(), "updates": self.updates}

    def load_state_dict(self, s: dict) -> None:
        for name in ("actor", "q1", "q2", "q1_target", "q2_target", "actor_opt", "critic_opt",
                     "alpha_opt"):
            getattr(self, name).load_state_dict(s[name])
        with torch.no_grad():
            self.log_alpha.copy_(s["log_alpha"])
        self.updates = s["updates"]

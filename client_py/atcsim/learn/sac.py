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
    n_step: int = 1              # rewards summed over this many steps before bootstrapping
    batch_size: int = 256
    buffer_size: int = 1_000_000
    random_steps: int = 100      # env steps with uniform random actions before the policy acts
    update_every: int = 2        # one update per this many env steps
    init_alpha: float = 1.0
    target_entropy_scale: float = 1.0  # target entropy = -scale * action_dim
    # Behaviour cloning on labelled transitions: this weight times the mean squared distance
    # between the actor's deterministic action and the demonstrator's, over the batch.
    bc_weight: float = 0.0
    # The hidden-to-hidden multiplies of the updates in bfloat16 (weights, the first and last
    # layers and the losses stay float32); acting and saved models are float32 throughout.
    bf16_hidden: bool = False


def _hidden_dtype(i: int, layers: int, bf16_hidden: bool) -> torch.dtype:
    """The multiply's precision in layer i of a network with ``layers`` layers: bfloat16 only
    between two hidden layers, where nearly all the work is and where a rounding of the
    activations averages out over the next layer's sum."""
    return torch.bfloat16 if bf16_hidden and 0 < i < layers - 1 else torch.float32


def mixed_mlp(net: nn.Sequential, x: torch.Tensor, bf16_hidden: bool) -> torch.Tensor:
    """``net(x)`` with the hidden-to-hidden multiplies in bfloat16 where asked; gradients reach
    the float32 weights through the casts."""
    linears = [m for m in net if isinstance(m, nn.Linear)]
    h = x
    for i, lin in enumerate(linears):
        dtype = _hidden_dtype(i, len(linears), bf16_hidden)
        h = F.linear(h.to(dtype), lin.weight.to(dtype), lin.bias.to(dtype))
        if i < len(linears) - 1:
            h = h.relu()
    return h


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
        return self.sample(mean, log_std)

    def sample(self, mean: torch.Tensor, log_std: torch.Tensor):
        """A squashed sample and its log density, from the network's outputs."""
        log_std = log_std.clamp(-20, 2)
        noise = torch.randn_like(mean)
        u = mean + log_std.exp() * noise
        action = torch.tanh(u)
        # The Gaussian's log density written out (torch.distributions costs more than the
        # arithmetic at these sizes), then the change of variables for tanh in its stable form.
        log_prob = (-0.5 * noise.square() - log_std).sum(-1) - _HALF_LOG_2PI * self.act_dim
        log_prob = log_prob - (2 * (_LOG_2 - u - F.softplus(-2 * u))).sum(-1)
        return action, log_prob


# Python floats: a numpy scalar in a tensor expression costs a conversion each time.
_HALF_LOG_2PI = 0.5 * float(np.log(2 * np.pi))
_LOG_2 = float(np.log(2))


class TwinCritic(nn.Module):
    """SAC's two Q networks as one: each layer holds both critics' weights [2, in, out], so a
    forward pass is one batched matrix multiply per layer for the pair. Each critic starts as
    its own nn.Linear stack would."""

    def __init__(self, inputs: int, hidden: int, layers: int, bf16_hidden: bool = False):
        super().__init__()
        self.bf16_hidden = bf16_hidden
        dims = [inputs] + [hidden] * layers + [1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for a, b in zip(dims[:-1], dims[1:]):
            pair = [nn.Linear(a, b) for _ in range(2)]
            self.weights.append(nn.Parameter(torch.stack([lin.weight.T for lin in pair])))
            self.biases.append(nn.Parameter(torch.stack([lin.bias[None] for lin in pair])))

    def forward(self, x: torch.Tensor, detach_params: bool = False) -> torch.Tensor:
        """Q values [2, batch] of inputs [batch, inputs]. With detach_params no gradient reaches
        the critics' parameters (the actor's loss), only the inputs."""
        h = x.expand(2, *x.shape)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if detach_params:
                w, b = w.detach(), b.detach()
            dtype = _hidden_dtype(i, last + 1, self.bf16_hidden)
            h = torch.baddbmm(b.to(dtype), h.to(dtype), w.to(dtype))
            if i < last:
                h = h.relu_()  # in place: baddbmm's backward does not read its output
        return h.squeeze(-1)


class SAC:
    """Actor, twin critics with targets, and a learned temperature. One update is one backward
    pass through the three losses and one fused AdamW step over all parameters: the actor's and
    the temperature's losses use the critics and the temperature before the step, as the
    critics' loss does."""

    def __init__(self, obs_dim: int, act_dim: int, config: SACConfig, seed: int = 0):
        torch.manual_seed(seed)
        self.config = config
        self.obs_dim, self.act_dim = obs_dim, act_dim
        c = config
        self.actor = Actor(obs_dim, act_dim, c.hidden, c.layers)
        self.critic = TwinCritic(obs_dim + act_dim, c.hidden, c.layers, c.bf16_hidden)
        self.critic_target = TwinCritic(obs_dim + act_dim, c.hidden, c.layers, c.bf16_hidden)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha = torch.tensor(np.log(c.init_alpha), dtype=torch.float32,
                                      requires_grad=True)
        self.target_entropy = -c.target_entropy_scale * act_dim
        params = [*self.actor.parameters(), *self.critic.parameters(), self.log_alpha]
        self.optimizer = torch.optim.AdamW(params, lr=c.lr, fused=True)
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

    def clone(self, obs, act) -> float:
        """One behaviour-cloning step of the actor alone: its deterministic actions toward the
        demonstrated ones. Returns the loss."""
        obs, act = torch.as_tensor(obs), torch.as_tensor(act)
        mean, _ = self._actor_out(obs).split(self.act_dim, dim=-1)
        loss = (torch.tanh(mean) - act).square().sum(-1).mean()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return loss.item()

    def update(self, obs, act, rew, next_obs, done, demo=None, label=None, discount=None,
               learn_actor: bool = True) -> Dict[str, float]:
        """One gradient step on a mini-batch; returns the losses. ``demo`` (1 for a transition
        with a demonstrator's action, else 0) selects where the behaviour-cloning term applies,
        toward ``label`` (default: the transition's own action). ``discount`` is each
        transition's γ^k (default γ: one-step returns). Without learn_actor only the critics
        learn (the actor and temperature stay)."""
        obs, act, next_obs = (torch.as_tensor(x) for x in (obs, act, next_obs))
        rew, done = torch.as_tensor(rew), torch.as_tensor(done)
        discount = self.config.gamma if discount is None else torch.as_tensor(discount)
        alpha = self.log_alpha.exp().detach()
        c = self.config
        with torch.no_grad():
            next_act, next_logp = self.actor.sample(*self._actor_out(next_obs).split(
                self.act_dim, dim=-1))
            q_next = self.critic_target(torch.cat([next_obs, next_act], -1)).amin(0)
            target = rew + discount * (1 - done) * (q_next - alpha * next_logp)
        critic_loss = (self.critic(torch.cat([obs, act], -1)) - target).square().mean(1).sum()
        if not learn_actor:
            self.optimizer.zero_grad(set_to_none=True)
            critic_loss.backward()
            self.optimizer.step()
            self._update_targets()
            return {"critic_loss": critic_loss.item(), "alpha": alpha.item()}
        mean, log_std = self._actor_out(obs).split(self.act_dim, dim=-1)
        new_act, logp = self.actor.sample(mean, log_std)
        q = self.critic(torch.cat([obs, new_act], -1), detach_params=True).amin(0)
        actor_loss = (alpha * logp - q).mean()
        if c.bc_weight > 0 and demo is not None:
            demo = torch.as_tensor(demo)
            target = act if label is None else torch.as_tensor(label)
            bc = ((torch.tanh(mean) - target).square().sum(-1) * demo).mean()
            actor_loss = actor_loss + c.bc_weight * bc
        alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self.optimizer.zero_grad(set_to_none=True)
        (critic_loss + actor_loss + alpha_loss).backward()
        self.optimizer.step()
        self._update_targets()
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss.item(),
                "alpha": alpha.item()}

    def _actor_out(self, obs: torch.Tensor) -> torch.Tensor:
        """The actor network's outputs in the updates' precision."""
        return mixed_mlp(self.actor.net, obs, self.config.bf16_hidden)

    @torch.no_grad()
    def _update_targets(self) -> None:
        for p, tp in zip(self.critic.parameters(), self.critic_target.parameters()):
            tp.lerp_(p, self.config.tau)
        self.updates += 1

    def state_dict(self) -> dict:
        return {"config": asdict(self.config), "obs_dim": self.obs_dim, "act_dim": self.act_dim,
                "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "critic_target": self.critic_target.state_dict(),
                "log_alpha": self.log_alpha.detach(), "optimizer": self.optimizer.state_dict(),
                "updates": self.updates}

    def load_state_dict(self, s: dict) -> None:
        if "critic" not in s:
            raise ValueError("this checkpoint is from the learner before the twin critic and the "
                             "single optimizer (its critics are q1 and q2); start a new run")
        for name in ("actor", "critic", "critic_target", "optimizer"):
            getattr(self, name).load_state_dict(s[name])
        with torch.no_grad():
            self.log_alpha.copy_(s["log_alpha"])
        self.updates = s["updates"]

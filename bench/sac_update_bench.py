"""Cost of one SAC update (batch 256, SA with N = 4: obs 36, action 2) for the paper's network and
the main job's, with the learner in client_py/atcsim/learn/sac.py beside the learner it replaced
(two critics, three optimizers, torch.distributions), measured in the same run, and the floor
the machine's float32 matrix multiply sets:

    .venv/bin/python bench/sac_update_bench.py [--networks 256x3,128x2] [--threads 2]

Samples per second through updates = batch size / time per update. The floor is the update's
multiply-add work (forward, backward and target passes of every layer) at the rate torch.mm
reaches on the network's largest layer, so it is what no float32 implementation on this CPU
beats. "now bf16" is the same learner with its hidden-to-hidden multiplies in bfloat16
(``--bf16-hidden``), which CPUs with AVX-512 BF16 or AMX run several times faster.
"""

import argparse
from dataclasses import replace
import importlib.util
import pathlib
import sys
import time

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

# Load sac.py alone: the atcsim package needs pyzmq and friends, which a system Python may lack.
_path = pathlib.Path(__file__).resolve().parents[1] / "client_py" / "atcsim" / "learn" / "sac.py"
_spec = importlib.util.spec_from_file_location("atcsim_sac", _path)
sac_module = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = sac_module  # dataclasses look their module up
_spec.loader.exec_module(sac_module)

OBS, ACT, BATCH = 36, 2, 256


class SeparateSAC:
    """The update the learner had before: two nn.Sequential critics, a torch.distributions
    policy, and three AdamW optimizers stepped one after the other."""

    def __init__(self, config):
        c = self.config = config
        mlp = sac_module.mlp
        self.actor_net = mlp(OBS, 2 * ACT, c.hidden, c.layers)
        self.q = [mlp(OBS + ACT, 1, c.hidden, c.layers) for _ in range(2)]
        self.q_target = [mlp(OBS + ACT, 1, c.hidden, c.layers) for _ in range(2)]
        for q, t in zip(self.q, self.q_target):
            t.load_state_dict(q.state_dict())
            t.requires_grad_(False)
        self.log_alpha = torch.zeros((), requires_grad=True)
        self.actor_opt = torch.optim.AdamW(self.actor_net.parameters(), lr=c.lr)
        self.critic_opt = torch.optim.AdamW([*self.q[0].parameters(), *self.q[1].parameters()],
                                            lr=c.lr)
        self.alpha_opt = torch.optim.AdamW([self.log_alpha], lr=c.lr)

    def actor(self, obs):
        mean, log_std = self.actor_net(obs).split(ACT, dim=-1)
        normal = torch.distributions.Normal(mean, log_std.clamp(-20, 2).exp())
        u = normal.rsample()
        log_prob = normal.log_prob(u).sum(-1) - (2 * (np.log(2) - u - F.softplus(-2 * u))).sum(-1)
        return torch.tanh(u), log_prob

    def update(self, obs, act, rew, next_obs, done):
        obs, act, next_obs = (torch.as_tensor(x) for x in (obs, act, next_obs))
        rew, done = torch.as_tensor(rew), torch.as_tensor(done)
        alpha, c = self.log_alpha.exp().detach(), self.config
        with torch.no_grad():
            next_act, next_logp = self.actor(next_obs)
            x = torch.cat([next_obs, next_act], -1)
            q_next = torch.min(self.q_target[0](x), self.q_target[1](x)).squeeze(-1)
            target = rew + c.gamma * (1 - done) * (q_next - alpha * next_logp)
        x = torch.cat([obs, act], -1)
        critic_loss = sum(F.mse_loss(q(x).squeeze(-1), target) for q in self.q)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        new_act, logp = self.actor(obs)
        x = torch.cat([obs, new_act], -1)
        actor_loss = (alpha * logp - torch.min(self.q[0](x), self.q[1](x)).squeeze(-1)).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        alpha_loss = -(self.log_alpha * (logp.detach() - ACT)).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()
        with torch.no_grad():
            for q, t in zip(self.q, self.q_target):
                for p, tp in zip(q.parameters(), t.parameters()):
                    tp.mul_(1 - c.tau).add_(p, alpha=c.tau)
        return critic_loss.item(), actor_loss.item()


def update_flops(hidden: int, layers: int) -> float:
    """Multiply-add work of one update: the target pass (actor and both critics forward), the
    critics' loss (forward and backward, 3x forward), and the actor's loss (actor forward and
    backward; both critics forward and back to their inputs, 2x forward)."""
    def forward(dims):
        return 2 * sum(a * b for a, b in zip(dims[:-1], dims[1:]))
    actor = forward([OBS] + [hidden] * layers + [2 * ACT])
    critic = forward([OBS + ACT] + [hidden] * layers + [1])
    return BATCH * (actor + 2 * critic + 2 * 3 * critic + 3 * actor + 2 * 2 * critic)


def matmul_rate(hidden: int) -> float:
    """FLOP/s of torch.mm on [batch, hidden] x [hidden, hidden], the networks' largest layer."""
    a, b = torch.randn(BATCH, hidden), torch.randn(hidden, hidden)
    for _ in range(20):
        torch.mm(a, b)
    n = max(200, int(2e9 / (2 * BATCH * hidden * hidden)))
    t0 = time.perf_counter()
    for _ in range(n):
        torch.mm(a, b)
    return n * 2 * BATCH * hidden * hidden / (time.perf_counter() - t0)


def ms_per_update(agent, batch, seconds: float) -> float:
    for _ in range(10):
        agent.update(*batch)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        agent.update(*batch)
        n += 1
    return (time.perf_counter() - t0) / n * 1000


def main():
    parser = argparse.ArgumentParser(description="ms per SAC update, this learner and the last")
    parser.add_argument("--networks", default="256x3,128x2",
                        help="HIDDENxLAYERS list: the paper's network, then the main job's")
    parser.add_argument("--threads", type=int, default=2, help="torch threads (the main job's)")
    parser.add_argument("--seconds", type=float, default=3.0, help="per measurement")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    rng = np.random.default_rng(0)
    batch = (rng.normal(size=(BATCH, OBS)).astype(np.float32),
             rng.uniform(-1, 1, (BATCH, ACT)).astype(np.float32),
             rng.normal(size=BATCH).astype(np.float32),
             rng.normal(size=(BATCH, OBS)).astype(np.float32), np.zeros(BATCH, np.float32))
    print(f"torch {torch.__version__}, {args.threads} threads, batch {BATCH}, obs {OBS}, "
          f"action {ACT}")
    print(f"{'network':>8} {'learner':>10} {'ms/update':>10} {'samples/s':>10} {'vs before':>10}"
          f" {'floor ms':>9} {'x floor':>8}")
    for spec in args.networks.split(","):
        hidden, layers = (int(v) for v in spec.split("x"))
        config = sac_module.SACConfig(hidden=hidden, layers=layers)
        floor_ms = update_flops(hidden, layers) / matmul_rate(hidden) * 1000
        before = ms_per_update(SeparateSAC(config), batch, args.seconds)
        now = ms_per_update(sac_module.SAC(OBS, ACT, config, seed=0), batch, args.seconds)
        bf16 = ms_per_update(sac_module.SAC(OBS, ACT, replace(config, bf16_hidden=True), seed=0),
                             batch, args.seconds)
        for name, ms in (("before", before), ("now", now), ("now bf16", bf16)):
            print(f"{spec:>8} {name:>10} {ms:10.2f} {BATCH / ms * 1000:10.0f} "
                  f"{before / ms:9.2f}x {floor_ms:9.2f} {ms / floor_ms:7.1f}x")


if __name__ == "__main__":
    main()

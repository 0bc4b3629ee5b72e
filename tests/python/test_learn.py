"""The learner: replay buffer, normaliser, SAC, trainer (tiny runs), evaluation, experiments."""

import csv
import json
import os
import subprocess
import sys
from dataclasses import asdict

import numpy as np
import pytest
import torch

import atcsim
from atcsim.learn.normalizer import ObsNormalizer
from atcsim.learn.policy import Policy
from atcsim.learn.replay import NStepReturns, ReplayBuffer
from atcsim.learn.rollout import run_scenarios, summarize
from atcsim.learn.sac import SAC, SACConfig, TwinCritic, mixed_mlp
from atcsim.learn.trainer import TrainConfig, Trainer
from conftest import BUILD


def test_replay_buffer_wraps_around():
    b = ReplayBuffer(5, 2, 1)
    for k in range(3):
        n = 2
        b.add(np.full((n, 2), k, np.float32), np.zeros((n, 1)), np.full(n, k), np.zeros((n, 2)),
              np.zeros(n))
    assert len(b) == 5
    assert sorted(b.rew.tolist()) == [0, 1, 1, 2, 2]  # the oldest entry was overwritten
    obs, act, rew, nxt, done, demo, label, discount = b.sample(64, np.random.default_rng(0))
    assert obs.shape == (64, 2) and set(rew.tolist()) <= {0.0, 1.0, 2.0}
    assert not demo.any()
    c = ReplayBuffer(5, 2, 1)
    c.load_state_dict(b.state_dict())
    assert np.array_equal(c.obs, b.obs) and c.pos == b.pos


def test_replay_buffer_labels_demonstrations_and_labelled_transitions():
    b = ReplayBuffer(6, 2, 1)
    zeros = np.zeros((2, 2), np.float32)
    b.add(zeros, np.full((2, 1), 0.5, np.float32), np.zeros(2), zeros, np.zeros(2))
    b.add(zeros, np.full((2, 1), 0.25, np.float32), np.ones(2), zeros, np.zeros(2), demo=True)
    b.add(zeros, np.full((2, 1), -1, np.float32), np.full(2, 2), zeros, np.zeros(2), demo=True,
          label=np.full((2, 1), 0.75, np.float32))
    assert b.demo[:6].tolist() == [0, 0, 1, 1, 1, 1]
    assert b.label[2:6, 0].tolist() == [0.25, 0.25, 0.75, 0.75]  # its own action, or the label
    c = ReplayBuffer(6, 2, 1)
    c.load_state_dict(b.state_dict())
    assert np.array_equal(c.label[:6], b.label[:6])
    old = {k: v for k, v in b.state_dict().items() if k != "label"}
    c.load_state_dict(old)  # a checkpoint from before labels: a demonstration's is its action
    assert np.array_equal(c.label[:6], c.act[:6])


def test_n_step_returns_sum_discounted_rewards_and_stop_where_an_aircraft_ends():
    # One env, two slots, three-step returns, gamma 0.5. Slot 0 flies four steps and ends with
    # the fourth (terminated); slot 1 flies two and is gone (truncated, not terminal).
    n = NStepReturns(3, 0.5, (1, 2), obs_dim=1, act_dim=1)
    out = []
    for t in range(4):
        obs = np.array([[[t], [10 + t]]], np.float32)
        rew = np.array([[1 + t, 10 + t]], np.float32)
        valid = np.array([[True, t < 2]])
        ends = np.array([[t == 3, t == 1]])
        term = np.array([[t == 3, False]])
        got = n.push(obs, obs, rew, obs + 1, term, valid, ends, np.zeros((1, 2), bool), obs)
        out += list(zip(*[x.tolist() for x in got]))
    by_start = {o[0]: (r, o2[0], d, g) for o, a, r, o2, d, g, lab, label in out}
    assert by_start == {
        10: (10 + 0.5 * 11, 12, 0, 0.25),         # slot 1: two steps, then gone
        11: (11, 12, 0, 0.5),
        0: (1 + 0.5 * 2 + 0.25 * 3, 3, 0, 0.125),  # slot 0: a full three-step return
        1: (2 + 0.5 * 3 + 0.25 * 4, 4, 1, 0.125),  # ends with the terminal step
        2: (3 + 0.5 * 4, 4, 1, 0.25),
        3: (4, 4, 1, 0.5)}
    one = NStepReturns(1, 0.99, (1, 2), obs_dim=1, act_dim=1)  # the paper's: each step as is
    o = np.ones((1, 2, 1), np.float32)
    r = np.array([[0.3, 0.7]], np.float32)
    got = one.push(o, o, r, o, np.zeros((1, 2), bool), np.array([[False, True]]),
                   np.zeros((1, 2), bool), np.zeros((1, 2), bool), o)
    assert got[2].tolist() == [np.float32(0.7)] and got[5].tolist() == [np.float32(0.99)]


def test_normalizer_keeps_flags_and_ignores_missing_neighbours():
    flags = np.array([False, True, False])
    samples = np.array([[1.0, 1.0, 10.0], [3.0, 1.0, 20.0], [5.0, 0.0, 0.0]], np.float32)
    n = ObsNormalizer.fit(samples, flags)
    assert n.mean[0] == pytest.approx(3.0)
    assert n.mean[1] == 0 and n.std[1] == 1  # the flag is untouched
    assert n.mean[2] == pytest.approx(15.0)  # the zero of the absent neighbour is not data
    out = n(samples)
    assert np.array_equal(out[:, 1], samples[:, 1])
    back = ObsNormalizer.from_state_dict(json.loads(json.dumps(n.state_dict())))
    assert np.allclose(back(samples), out)


def test_sac_acts_in_bounds_and_fits_a_fixed_target():
    sac = SAC(6, 2, SACConfig(hidden=64, layers=2), seed=1)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(256, 6)).astype(np.float32)
    a = sac.act(obs)
    assert a.shape == (256, 2) and (np.abs(a) <= 1).all()
    assert np.array_equal(sac.act(obs[:4], deterministic=True),
                          sac.act(obs[:4], deterministic=True))
    batch = (obs, rng.uniform(-1, 1, (256, 2)).astype(np.float32),
             np.ones(256, np.float32), obs, np.ones(256, np.float32))  # terminal: target = r
    first = sac.update(*batch)["critic_loss"]
    for _ in range(150):
        last = sac.update(*batch)["critic_loss"]
    assert last < 0.2 * first


def test_bf16_hidden_multiplies_stay_near_float32_and_keep_float32_weights():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(256, 6)).astype(np.float32)
    batch = (obs, rng.uniform(-1, 1, (256, 2)).astype(np.float32),
             np.ones(256, np.float32), obs, np.ones(256, np.float32))  # terminal: target = r
    exact = SAC(6, 2, SACConfig(hidden=64, layers=3), seed=1)
    mixed = SAC(6, 2, SACConfig(hidden=64, layers=3, bf16_hidden=True), seed=1)
    x = torch.as_tensor(obs)
    assert torch.equal(mixed_mlp(exact.actor.net, x, False), exact.actor.net(x))
    torch.manual_seed(5)
    want = exact.update(*batch)
    torch.manual_seed(5)
    got = mixed.update(*batch)
    assert got != want  # the hidden layers really ran in bfloat16
    assert got["critic_loss"] == pytest.approx(want["critic_loss"], rel=0.02)
    assert got["actor_loss"] == pytest.approx(want["actor_loss"], rel=0.02)
    params = [*mixed.actor.parameters(), *mixed.critic.parameters(),
              *mixed.critic_target.parameters()]
    assert all(p.dtype == torch.float32 for p in params)
    for _ in range(150):
        last = mixed.update(*batch)["critic_loss"]
    assert last < 0.2 * got["critic_loss"]  # it learns as float32 does (the test above)
    assert mixed.act(obs[:4], deterministic=True).dtype == np.float32


def test_the_twin_critic_is_two_mlps_and_can_hold_its_parameters_back():
    critic = TwinCritic(5, 8, 2)
    x = torch.randn(7, 5, requires_grad=True)
    q = critic(x)
    assert q.shape == (2, 7)
    for k in range(2):  # each critic on its own, layer by layer
        h = x
        for i, (w, b) in enumerate(zip(critic.weights, critic.biases)):
            h = h @ w[k] + b[k]
            h = torch.relu(h) if i < len(critic.weights) - 1 else h
        assert torch.allclose(q[k], h.squeeze(-1), atol=1e-6)
    assert not torch.equal(q[0], q[1])  # two initialisations, not one copied
    critic(x, detach_params=True).sum().backward()
    assert all(p.grad is None for p in critic.parameters()) and x.grad is not None


def test_sac_resumes_to_the_same_update_and_refuses_an_old_checkpoint():
    config = SACConfig(hidden=16, layers=2)
    rng = np.random.default_rng(3)
    batch = (rng.normal(size=(32, 6)).astype(np.float32),
             rng.uniform(-1, 1, (32, 2)).astype(np.float32), rng.normal(size=32).astype(np.float32),
             rng.normal(size=(32, 6)).astype(np.float32), np.zeros(32, np.float32))
    first = SAC(6, 2, config, seed=1)
    for _ in range(3):
        first.update(*batch)
    second = SAC(6, 2, config, seed=2)
    second.load_state_dict(first.state_dict())
    torch.manual_seed(9)
    want = first.update(*batch)
    torch.manual_seed(9)
    assert second.update(*batch) == want
    old = {k: v for k, v in first.state_dict().items() if not k.startswith("critic")}
    with pytest.raises(ValueError, match="before the twin critic"):
        second.load_state_dict(old)


def test_trainer_tiny_run_logs_validates_keeps_best_and_resumes(server, tmp_path):
    config = TrainConfig(env="SA", num_aircraft=5, num_neighbours=2, episodes=3,
                         validate_every=2, validation_scenarios=2, keep_best=1,
                         normalizer_episodes=1, checkpoint_every=1,
                         params={"max_time_s": 100},  # 20-step episodes
                         sac=SACConfig(hidden=32, layers=2, batch_size=32, random_steps=10))
    out = str(tmp_path / "run")
    t = Trainer(config, out, endpoint=server.endpoint, progress=False)
    summary = t.run()
    assert summary["episodes"] == 3 and summary["updates"] > 0
    assert 0 < summary["share_stepping_envs"] < 1 and summary["ms_per_update"] > 0
    assert summary["share_checkpointing"] > 0  # a checkpoint every episode
    # Each share is timed apart from the others: together they are at most the wall time.
    assert sum(v for k, v in summary.items() if k.startswith("share_")) <= 1
    rows = list(csv.DictReader(open(os.path.join(out, "train.csv"))))
    assert [int(r["episode"]) for r in rows] == [1, 2, 3]
    assert all(int(r["steps"]) <= 20 for r in rows)
    val = list(csv.DictReader(open(os.path.join(out, "validation.csv"))))
    assert [int(r["episode"]) for r in val] == [2]
    best = json.load(open(os.path.join(out, "best", "index.json")))
    assert len(best) == 1 and os.path.exists(best[0]["path"])
    policy = Policy.load(best[0]["path"])
    assert policy.env_config["num_neighbours"] == 2
    # Resume: the counters continue from the checkpoint. A run made before a setting existed
    # resumes with that setting's default.
    with open(os.path.join(out, "config.json")) as f:
        saved = json.load(f)
    del saved["sac"]["bf16_hidden"], saved["selection_scenarios"]
    with open(os.path.join(out, "config.json"), "w") as f:
        json.dump(saved, f)
    config.episodes = 5
    t2 = Trainer(config, out, endpoint=server.endpoint, resume=True, progress=False)
    assert t2.run()["episodes"] == 5
    rows = list(csv.DictReader(open(os.path.join(out, "train.csv"))))
    assert [int(r["episode"]) for r in rows] == [1, 2, 3, 4, 5]


def test_the_kept_models_are_ranked_again_on_train_scenarios_training_does_not_play(
        server, tmp_path):
    config = TrainConfig(env="SA", num_aircraft=5, num_neighbours=2, episodes=8,
                         validate_every=2, validation_scenarios=2, keep_best=3,
                         selection_scenarios=3, normalizer_episodes=1,
                         params={"max_time_s": 100},
                         sac=SACConfig(hidden=32, layers=2, batch_size=32, random_steps=10))
    out = str(tmp_path / "run")
    summary = Trainer(config, out, endpoint=server.endpoint, progress=False).run()
    best = json.load(open(os.path.join(out, "best", "index.json")))
    assert len(best) == 3 and best == summary["best"]
    rewards = [b["selection"]["reward"] for b in best]
    assert rewards == sorted(rewards, reverse=True)
    venv = atcsim.vector_env(config.env_config(), 3, endpoint=server.endpoint)
    for b in best:  # each figure is the model's own on the last three train scenarios
        episodes = run_scenarios(venv, Policy.load(b["path"]), "train",
                                 range((1 << 32) - 3, 1 << 32))
        assert b["selection"]["reward"] == pytest.approx(
            np.mean([e["episode_return"] for e in episodes]))
    venv.close()
    with pytest.raises(ValueError, match="selection_scenarios must be >= 0"):
        Trainer(TrainConfig(selection_scenarios=-1), str(tmp_path / "x"),
                endpoint=server.endpoint)


def test_global_termination_never_stores_a_terminal_when_every_episode_truncates(server,
                                                                                   tmp_path):
    config = TrainConfig(env="PA", num_aircraft=4, num_neighbours=2, episodes=2,
                         termination="global", validate_every=100, normalizer_episodes=1,
                         params={"max_time_s": 50},
                         sac=SACConfig(hidden=16, layers=1, batch_size=8, random_steps=5))
    t = Trainer(config, str(tmp_path / "g"), endpoint=server.endpoint, progress=False)
    t.run()
    ck = torch.load(str(tmp_path / "g" / "checkpoint.pt"), weights_only=False)
    done = ck["replay"]["done"]
    assert len(done) == 2 * 10 * 4  # 2 episodes x 10 steps x 4 agents, nobody exits in 50 s
    assert done.sum() == 0  # truncation is not terminal


def test_evaluation_matches_the_cpp_baseline(server):
    from atcsim.evaluate import evaluate
    result = evaluate({"env": "SA"}, None, [10], 5, server.endpoint, batch=3)
    ours = result["table"][0]["none"]
    out = subprocess.run([str(BUILD / "atcsim-baseline"), "--aircraft", "10", "--scenarios", "5",
                          "--csv", "/dev/stdout"], capture_output=True, text=True,
                         check=True).stdout
    rows = [r for r in csv.DictReader(line for line in out.splitlines() if "," in line)]
    assert ours["intrusions"] == pytest.approx(np.mean([int(r["intrusions"]) for r in rows]))
    assert ours["distance_overhead"] == pytest.approx(
        np.mean([float(r["distance_overhead"]) for r in rows]))


def test_run_scenarios_and_summarize(server):
    venv = atcsim.vector_env({"env": "PL5", "num_aircraft": 6}, 4, endpoint=server.endpoint)
    eps = run_scenarios(venv, None, "validation", range(6))
    assert [e["scenario_index"] for e in eps] == list(range(6))
    s = summarize(eps)
    assert s["episodes"] == 6 and s["actions_per_aircraft"] == 0 and s["exited"] == 1.0
    venv.close()


def test_cli_evaluate(server, tmp_path):
    out = subprocess.run([sys.executable, "-m", "atcsim.evaluate", "--policy", "none",
                          "--aircraft", "10", "--scenarios", "3", "--endpoint", server.endpoint,
                          "--csv", str(tmp_path / "e.csv")], capture_output=True, text=True,
                         check=True).stdout
    assert "| 10 | no action |" in out


def test_pictures(server, tmp_path):
    from atcsim.learn.plots import record_scenario, scenario_picture, training_curves
    venv = atcsim.vector_env({"env": "SA", "num_aircraft": 6}, 1, endpoint=server.endpoint,
                             with_state=True)
    rec = record_scenario(venv, None, "test", 1)
    venv.close()
    assert rec["tracks"].shape[1:] == (6, 4) and rec["episode"]["actions"] == 0
    assert len(rec["intrusions"]) == rec["episode"]["intrusions"]
    scenario_picture({"no action": rec}, str(tmp_path / "s.png"))
    run = tmp_path / "r"
    run.mkdir()
    (run / "train.csv").write_text("episode,reward,intrusions,actions_per_aircraft\n1,-5,3,0.5\n"
                                   "2,-4,2,0.4\n")
    (run / "validation.csv").write_text("episode,reward,intrusions,actions_per_aircraft\n"
                                        "2,-3,1,0.2\n")
    training_curves({"r": str(run)}, str(tmp_path / "c.png"))
    assert (tmp_path / "s.png").stat().st_size > 10000 and (tmp_path / "c.png").exists()


def test_trainer_with_a_time_budget_and_a_progress_bar(server, tmp_path):
    config = TrainConfig(env="PA", num_aircraft=4, num_neighbours=2, episodes=1000,
                         max_minutes=0.05, validate_every=1000, normalizer_episodes=1,
                         params={"max_time_s": 50},
                         sac=SACConfig(hidden=16, layers=1, batch_size=8, random_steps=5))
    summary = Trainer(config, str(tmp_path / "t"), endpoint=server.endpoint,
                      progress=True).run()
    assert 0 < summary["episodes"] < 1000  # stopped by the budget, not the episode cap
    assert summary["wall_s"] < 60


def test_behaviour_cloning_pulls_the_actor_to_the_demonstrated_actions():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(256, 6)).astype(np.float32)
    demo_act = np.tile(np.array([[0.6, -0.4]], np.float32), (256, 1))
    batch = (obs, demo_act, np.zeros(256, np.float32), obs, np.ones(256, np.float32))

    def distance_after(bc_weight, demo):
        sac = SAC(6, 2, SACConfig(hidden=64, layers=2, bc_weight=bc_weight), seed=1)
        for _ in range(200):
            sac.update(*batch, demo=demo)
        return np.abs(sac.act(obs, deterministic=True) - demo_act).mean()

    ones, zeros = np.ones(256, np.float32), np.zeros(256, np.float32)
    assert distance_after(10.0, ones) < 0.06
    assert distance_after(10.0, zeros) > 0.3  # only demonstrated transitions are cloned
    assert distance_after(0.0, ones) > 0.3
    cloned = SAC(6, 2, SACConfig(hidden=64, layers=2), seed=1)
    for _ in range(200):
        cloned.clone(obs, demo_act)
    assert np.abs(cloned.act(obs, deterministic=True) - demo_act).mean() < 0.05


def test_demonstrations_are_the_server_policy_s_episodes_and_are_marked(server, tmp_path):
    params = {"max_time_s": 100}
    config = TrainConfig(env="SA", num_aircraft=6, num_neighbours=2, episodes=3,
                         validate_every=100, normalizer_episodes=1, params=params,
                         demo_policy="mvp", demo_episodes=2, bc_updates=1000,
                         sac=SACConfig(hidden=16, layers=1, batch_size=16, bc_weight=1.0))
    out = tmp_path / "run"
    summary = Trainer(config, str(out), endpoint=server.endpoint, progress=False).run()
    # The cloning steps are timed as cloning, not as acting.
    assert summary["share_acting"] < summary["share_cloning_and_warmup"]
    rows = list(csv.DictReader(open(out / "train.csv")))
    # One env from train scenario 0: the first two episodes are MVP's on scenarios 0 and 1.
    venv = atcsim.vector_env(config.env_config(), 1, endpoint=server.endpoint)
    mvp = run_scenarios(venv, "mvp", "train", [0, 1])
    venv.close()
    assert sum(e["actions"] for e in mvp) > 0
    for row, e in zip(rows[:2], mvp):
        assert (int(row["actions"]), int(row["intrusions"])) == (e["actions"], e["intrusions"])
        assert float(row["reward"]) == pytest.approx(e["episode_return"])
    demo = torch.load(out / "checkpoint.pt", weights_only=False)["replay"]["demo"].numpy()
    first_two = sum(int(r["steps"]) for r in rows[:2])
    assert 0 < demo.sum() < len(demo) and demo[:demo.argmin()].all()
    assert demo.argmin() <= first_two * 6
    with pytest.raises(ValueError, match="demo_episodes needs demo_policy"):
        Trainer(TrainConfig(demo_episodes=5), str(tmp_path / "x"), endpoint=server.endpoint)
    with pytest.raises(ValueError, match="demo_labels needs demo_policy"):
        Trainer(TrainConfig(demo_labels=True), str(tmp_path / "x"), endpoint=server.endpoint)
    with pytest.raises(atcsim.AtcsimError, match="mvp"):  # the error names the choices
        Trainer(TrainConfig(env="SA", num_aircraft=6, num_neighbours=2, episodes=1,
                            normalizer_episodes=1, params=params, demo_policy="nope",
                            demo_episodes=1), str(tmp_path / "y"), endpoint=server.endpoint,
                progress=False).run()


def test_with_demo_labels_the_learner_s_transitions_carry_the_demonstrator_s_actions(
        server, tmp_path):
    config = TrainConfig(env="SA", num_aircraft=6, num_neighbours=2, episodes=4,
                         validate_every=100, normalizer_episodes=1, params={"max_time_s": 100},
                         demo_policy="mvp", demo_episodes=2, demo_labels=True,
                         sac=SACConfig(hidden=16, layers=1, batch_size=16, bc_weight=1.0,
                                       random_steps=10_000))
    out = tmp_path / "run"
    Trainer(config, str(out), endpoint=server.endpoint, progress=False).run()
    replay = {k: np.asarray(v) for k, v in
              torch.load(out / "checkpoint.pt", weights_only=False)["replay"].items()}
    assert replay["demo"].all()  # every transition is labelled
    rows = list(csv.DictReader(open(out / "train.csv")))
    first_two = sum(int(r["steps"]) for r in rows[:2])
    own = slice(first_two * 6, None)  # past the demonstrations (at most 6 agents a step)
    act, label = replay["act"][own], replay["label"][own]
    assert len(act) > 0
    # The learner acted at random; the labels are MVP's: mostly no action, some turns.
    assert not np.array_equal(act, label)
    idle = np.all(label == np.array([-1, 0], np.float32), axis=1)
    assert 0.5 < idle.mean() < 1
    # The demonstrated transitions are labelled with their own actions.
    assert np.array_equal(replay["label"][:10], replay["act"][:10])


def test_a_saved_model_reloads_to_the_same_actions(tmp_path):
    normalizer = ObsNormalizer(np.zeros(6, np.float32), np.ones(6, np.float32))
    sac = SAC(6, 2, SACConfig(hidden=32, layers=2), seed=3)
    policy = Policy(sac.actor, normalizer, {"env": "SA", "num_neighbours": 1})
    obs = np.random.default_rng(1).normal(size=(50, 6)).astype(np.float32)
    policy.save(str(tmp_path / "m.pt"))
    again = Policy.load(str(tmp_path / "m.pt"))
    assert np.array_equal(again(obs), policy(obs))


def _snapshot(directory):
    return {p: p.read_bytes() for p in sorted(directory.rglob("*")) if p.is_file()}


def test_a_run_directory_that_cannot_take_the_run_is_refused_and_left_as_it_was(server,
                                                                                 tmp_path):
    config = TrainConfig(env="PA", num_aircraft=4, num_neighbours=2, episodes=1,
                         validate_every=100, normalizer_episodes=1, params={"max_time_s": 50},
                         sac=SACConfig(hidden=16, layers=1, batch_size=8, random_steps=5))
    run = tmp_path / "run"
    Trainer(config, str(run), endpoint=server.endpoint, progress=False).run()
    before = _snapshot(run)
    with pytest.raises(ValueError, match="already holds a training run"):
        Trainer(config, str(run), endpoint=server.endpoint)
    other = TrainConfig.from_dict({**asdict(config), "num_aircraft": 5})
    with pytest.raises(ValueError, match="num_aircraft: 4 in the run, 5 given"):
        Trainer(other, str(run), endpoint=server.endpoint, resume=True)
    assert _snapshot(run) == before
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "train.csv").write_text("episode\n1\n")
    with pytest.raises(ValueError, match="not a run that can be resumed"):
        Trainer(config, str(broken), endpoint=server.endpoint, resume=True)
    assert _snapshot(broken) == {broken / "train.csv": b"episode\n1\n"}
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="is a file"):
        Trainer(config, str(tmp_path / "file"), endpoint=server.endpoint, resume=True)
    out = subprocess.run([sys.executable, "-m", "atcsim.train", "--env", "PA", "--out", str(run)],
                         capture_output=True, text=True)
    assert out.returncode == 2 and "already holds a training run" in out.stderr
    assert _snapshot(run) == before


def test_a_model_of_another_kind_or_env_is_refused_naming_which(server, tmp_path):
    from atcsim.evaluate import evaluate
    normalizer = ObsNormalizer(np.zeros(18, np.float32), np.ones(18, np.float32))
    sac = SAC(18, 2, SACConfig(hidden=16, layers=1), seed=0)
    model = str(tmp_path / "sa_n2.pt")
    Policy(sac.actor, normalizer, {"env": "SA", "num_neighbours": 2}).save(model)
    policy = Policy.load(model)
    with pytest.raises(ValueError, match="size 18 \\(N = 2\\); this env's have size 36"):
        evaluate({"env": "SA", "num_neighbours": 4}, policy, [10], 2, server.endpoint)
    with pytest.raises(ValueError, match="trained on env SA, not PA"):
        evaluate({"env": "PA", "num_neighbours": 2}, policy, [10], 2, server.endpoint)
    (tmp_path / "sb3.zip").write_bytes(b"PK\x03\x04 not torch")
    torch.save({"policy": {}}, tmp_path / "other.pt")
    torch.save({"sac": {}, "state": {}}, tmp_path / "checkpoint.pt")
    torch.save({"format": "atcsim.policy.jax/1"}, tmp_path / "jax.pt")
    for name, message in (("sb3.zip", "torch cannot read it"),
                          ("other.pt", "it lacks actor"),
                          ("checkpoint.pt", "a training checkpoint, not a model"),
                          ("jax.pt", "format 'atcsim.policy.jax/1'")):
        with pytest.raises(ValueError, match=message):
            Policy.load(str(tmp_path / name))
    out = subprocess.run([sys.executable, "-m", "atcsim.evaluate", "--model", model, "--env",
                          "PA", "--endpoint", server.endpoint, "--scenarios", "2"],
                         capture_output=True, text=True)
    assert out.returncode == 2 and "trained on env SA, not PA" in out.stderr


def test_the_report_trains_from_demonstrations_evaluates_and_writes(tmp_path):
    out = tmp_path / "report"
    args = ("--hidden 16 --layers 1 --batch-size 16 --num-envs 2 --validate-every 1 "
            "--validation-scenarios 1 --demo-policy geometric --demo-episodes 2 --bc-updates 5 "
            "--critic-warmup-updates 2 --bc-weight 1")
    run = subprocess.run([sys.executable, "-m", "atcsim.report", "--minutes", "0.1",
                          "--scenarios", "2", "--out", str(out), "--train-args", args],
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    report = (out / "report.md").read_text()
    for line in ("| 15 | model |", "| 15 | mvp |", "| 15 | geometric |", "| 15 | no action |",
                 "cloning demonstrations"):
        assert line in report
    rows = list(csv.DictReader(open(out / "run" / "train.csv")))
    assert len(rows) > 2  # past the two demonstrated episodes

"""Policies the server runs (PolicyRequest): the MVP resolver through vector_env and
python -m atcsim.evaluate, against atcsim-baseline --policy mvp in C++."""

import csv
import subprocess

import numpy as np
import pytest

import atcsim
from atcsim._proto import pb
from atcsim.errors import AtcsimError
from atcsim.evaluate import evaluate
from conftest import BUILD


def test_the_hello_lists_mvp_and_its_actions_are_valid_joint_actions(server):
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 12}, 3, endpoint=server.endpoint,
                            seed=2)
    env.reset()
    actions = env.policy_actions("mvp")
    assert actions.shape == env.action_space.shape and actions.dtype == np.float32
    assert env.action_space.contains(actions)
    assert np.array_equal(env.policy_actions("mvp", env_ids=[2, 0]), actions[[2, 0]])
    before = env.step(env.no_action())[0]
    env.close()
    with atcsim.Connection(server.endpoint) as conn:
        assert "mvp" in conn.call("hello", pb.HelloRequest()).policies
    assert before.shape == (3, 12, 36)


def test_bad_policy_requests_are_refused_by_name(server):
    env = atcsim.vector_env({"env": "PA", "num_aircraft": 4}, 2, endpoint=server.endpoint)
    with pytest.raises(AtcsimError, match="env 0 has not been reset"):
        env.policy_actions("mvp")
    env.reset()
    with pytest.raises(AtcsimError, match="policy=voltage: unknown policy; known: mvp, geometric"):
        env.policy_actions("voltage")
    with pytest.raises(AtcsimError, match="env_ids"):
        env.policy_actions("mvp", env_ids=[5])
    obs, *_ = env.step(env.policy_actions("mvp"))  # the pool is unharmed
    assert obs.shape == (2, 4, 36)
    env.close()


@pytest.mark.parametrize("name,resolver", [("SA", "mvp"), ("PL5", "mvp"), ("SA", "geometric"),
                                           ("PL5", "geometric")])
def test_evaluate_with_a_resolver_gives_what_the_cpp_tool_gives(server, name, resolver):
    ours = evaluate({"env": name}, resolver, [10], 6, server.endpoint, batch=4,
                    policy_name=resolver)["table"][0][resolver]
    out = subprocess.run([str(BUILD / "atcsim-baseline"), "--env", name, "--policy", resolver,
                          "--aircraft", "10", "--scenarios", "6", "--csv", "/dev/stdout"],
                         capture_output=True, text=True, check=True).stdout
    rows = list(csv.DictReader(line for line in out.splitlines() if "," in line))
    assert len(rows) == 6 and {r["policy"] for r in rows} == {resolver}
    assert ours["intrusions"] == pytest.approx(np.mean([int(r["intrusions"]) for r in rows]))
    assert ours["actions_per_aircraft"] == pytest.approx(
        np.mean([int(r["actions"]) / 10 for r in rows]))
    assert ours["distance_overhead"] == pytest.approx(
        np.mean([float(r["distance_overhead"]) for r in rows]))
    assert ours["actions_per_aircraft"] > 0


def test_the_table_shows_a_policy_then_mvp_then_no_action(server):
    from atcsim.evaluate import format_table

    result = evaluate({"env": "SA"}, None, [10], 3, server.endpoint, batch=3)
    mvp = evaluate({"env": "SA"}, "mvp", [10], 3, server.endpoint, batch=3, baseline=False,
                   policy_name="mvp")
    result["table"][0]["mvp"] = mvp["table"][0]["mvp"]
    result["table"][0]["model"] = mvp["table"][0]["mvp"]
    rows = [line.split("|")[2].strip() for line in format_table(result).splitlines()[2:]]
    assert rows == ["model", "mvp", "no action"]
    assert [line.split("|")[2].strip() for line in format_table(result, "mvp").splitlines()[2:]] \
        == ["mvp", "no action"]

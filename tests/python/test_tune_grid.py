"""The experiment grid on Ray Tune (python -m atcsim.experiments), on a local Ray: trials train
and are evaluated into OUT/NAME and one table, a finished grid run again trains nothing, a grid
interrupted mid-run resumes its trial from the checkpoint Tune stored, trials use the servers
given, and Ray's multi-node test cluster spreads them over its nodes."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

ONLY = "SA_individual_N2_M10"
TRAIN = ("--num-envs 2 --hidden 16 --layers 1 --batch-size 32 --validate-every 5 "
         "--validation-scenarios 2 --torch-threads 1")


def grid(out, *extra, wait=True):
    cmd = [sys.executable, "-m", "atcsim.experiments", "--profile", "tiny", "--ray",
           "--out", str(out), "--only", ONLY, "--train-arg", TRAIN, *extra]
    if not wait:
        return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600)


def episodes(run_dir: pathlib.Path) -> list:
    with open(run_dir / "train.csv") as f:
        return [int(line.split(",")[0]) for line in f.readlines()[1:]]


def starts(run_dir: pathlib.Path) -> list:
    """Each start of the run's trial: its node and the episode it started from."""
    return [json.loads(line) for line in (run_dir / "starts.jsonl").read_text().splitlines()]


def test_a_grid_runs_as_tune_trials_and_a_finished_one_is_kept(tmp_path):
    run = grid(tmp_path)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    run_dir = tmp_path / ONLY
    assert json.loads((run_dir / "eval.json").read_text())[0]["num_aircraft"] == 10
    assert ONLY in (tmp_path / "results.md").read_text()
    trained = episodes(run_dir)
    assert trained[:3] == [1, 2, 3]  # two envs may end the last two episodes in one step
    again = grid(tmp_path)
    assert again.returncode == 0 and "resuming the grid" in again.stdout
    assert episodes(run_dir) == trained  # nothing trained again
    assert len(starts(run_dir)) == 1


def test_an_interrupted_grid_resumes_from_its_checkpoint(tmp_path):
    longer = ["--train-arg", "--episodes 30 --checkpoint-every 5"]
    driver = grid(tmp_path, *longer, wait=False)
    storage = tmp_path / "tune"
    deadline = time.monotonic() + 300
    while not list(storage.glob("*/checkpoint_*/train.csv")):
        assert driver.poll() is None, driver.stdout.read()[-3000:]
        assert time.monotonic() < deadline, "no checkpoint within 300 s"
        time.sleep(0.5)
    time.sleep(3)  # the trial wrote its checkpoint; give the driver time to take the report
    driver.send_signal(signal.SIGINT)  # as Ctrl-C: Tune saves the experiment and stops
    driver.wait(timeout=120)
    assert not (tmp_path / ONLY / "eval.json").exists()
    run = grid(tmp_path, *longer)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    run_dir = tmp_path / ONLY
    first, resumed = starts(run_dir)
    assert first["from_episode"] == 0 and resumed["from_episode"] >= 5
    played = episodes(run_dir)
    assert played == list(range(1, len(played) + 1)) and len(played) >= 30  # continued
    assert (run_dir / "eval.json").exists()


def test_trials_share_out_the_servers_given(server, tmp_path):
    import atcsim
    second = atcsim.LocalServer(bind="tcp://127.0.0.1:0", threads=1)
    try:
        names = ["RE_individual_N4_M15", "PA_individual_N4_M15"]
        run = grid(tmp_path, "--parallel", "1", "--endpoints",
                   f"{server.endpoint},{second.endpoint}", "--only", ",".join(names),
                   "--train-arg", "--param max_time_s=100")
        assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
        used = {starts(tmp_path / name)[0]["server"] for name in names}
        assert used == {server.endpoint, second.endpoint}
        table = (tmp_path / "results.md").read_text()
        assert all(f"| {name} | 10 |" in table for name in names)
    finally:
        second.stop()


def test_a_server_that_does_not_answer_is_named_and_nothing_is_written(tmp_path):
    import zmq
    silent = zmq.Context.instance().socket(zmq.ROUTER)  # accepts, never replies
    port = silent.bind_to_random_port("tcp://127.0.0.1")
    try:
        t0 = time.monotonic()
        run = grid(tmp_path / "g", "--endpoints", f"tcp://127.0.0.1:{port}")
        assert run.returncode != 0
        assert f"server tcp://127.0.0.1:{port} does not answer" in run.stderr
        assert time.monotonic() - t0 < 60
        assert not (tmp_path / "g").exists()
    finally:
        silent.close(linger=0)


def test_a_directory_that_holds_no_grid_is_refused_and_left_as_it_was(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    run = grid(tmp_path)
    assert run.returncode != 0
    assert f"{tmp_path} holds no grid to resume" in run.stderr
    assert sorted(os.listdir(tmp_path)) == ["notes.txt"]
    run = grid(tmp_path / "notes.txt")
    assert run.returncode != 0 and "is a file, not a grid directory" in run.stderr
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_trials_spread_over_the_nodes_of_a_cluster_and_resume_there(tmp_path):
    """Ray's own multi-node test cluster: two nodes of one CPU each, so the grid's two trials
    (one CPU each) run one on each node, each with its node's server (--ray-server node); the
    grid is interrupted after a checkpoint and the same command resumes it on the cluster."""
    from ray.cluster_utils import Cluster
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    names = ("SA_individual_N2_M10", "SA_global_N2_M10")
    try:
        cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        cmd = [sys.executable, "-m", "atcsim.experiments", "--profile", "tiny", "--ray",
               cluster.address, "--ray-server", "node", "--out", str(tmp_path), "--only",
               ",".join(names), "--train-arg", TRAIN,
               "--train-arg", "--episodes 30 --checkpoint-every 5"]
        driver = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True)
        deadline = time.monotonic() + 300
        while not list((tmp_path / "tune").glob("*/checkpoint_*/train.csv")):
            assert driver.poll() is None, driver.stdout.read()[-3000:]
            assert time.monotonic() < deadline, "no checkpoint within 300 s"
            time.sleep(0.5)
        time.sleep(3)  # as above: the driver takes the checkpoint's report
        driver.send_signal(signal.SIGINT)
        driver.wait(timeout=120)
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
        runs = [starts(tmp_path / name) for name in names]
        first = [r[0] for r in runs]
        assert len({s["node"] for s in first}) == 2
        assert len({s["server"] for s in first}) == 2  # each its own node's
        assert all(s["server"].startswith("ipc://") for s in first)
        # The trial that had checkpointed continues from there; one that had not starts again.
        assert any(r[-1]["from_episode"] >= 5 for r in runs if len(r) > 1)
        for name in names:
            played = episodes(tmp_path / name)
            assert played == list(range(1, len(played) + 1)) and len(played) >= 30
            assert (tmp_path / name / "eval.json").exists()
    finally:
        cluster.shutdown()


def test_an_unreachable_ray_address_is_named_at_once(tmp_path):
    t0 = time.monotonic()
    run = grid(tmp_path, "--ray", "127.0.0.1:1")
    assert run.returncode != 0
    assert "cannot reach the Ray cluster at 127.0.0.1:1" in run.stderr
    assert time.monotonic() - t0 < 60
    assert not (tmp_path / "tune").exists()

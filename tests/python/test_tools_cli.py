"""The project's command-line tools: --help prints a usage and exits 0; a bad argument exits 2
with one line naming it, before the tool does any work; an endpoint that cannot be bound, 1."""

import subprocess

import pytest

from conftest import BUILD, REPO

# atcsim-bench-core is built in the plain build only (scripts/sanitize.sh leaves benches out).
TOOLS = {
    "atcsim-server": BUILD / "atcsim-server",
    "atcsim-echo": BUILD / "atcsim-echo",
    "atcsim-baseline": BUILD / "atcsim-baseline",
    "atcsim-rollout": BUILD / "atcsim-rollout",
    "atcsim-digest": BUILD / "atcsim-digest",
    "atcsim-bench-core": REPO / "build" / "atcsim-bench-core",
}

# (tool, arguments, what the error line must say)
BAD_ARGUMENTS = [
    ("atcsim-server", ["--thread", "2"], "unknown flag --thread"),
    ("atcsim-server", ["--threads"], "flag --threads needs a value"),
    ("atcsim-echo", ["tcp://127.0.0.1:*", "ten"], "BUSY_US=ten"),
    ("atcsim-echo", ["--busy", "5"], "unexpected argument '--busy'"),
    ("atcsim-baseline", ["--scenario", "5"], "unknown flag --scenario"),
    ("atcsim-rollout", ["--seed"], "flag --seed needs a value"),
    ("atcsim-digest", ["--seed", "1"], "unexpected argument '--seed'"),
    ("atcsim-bench-core", ["--pool-envs", "1", "--seconds"], "flag --seconds needs a value"),
    ("atcsim-bench-core", ["--envs", "SA,XX"], "env=XX: unknown environment"),
    ("atcsim-bench-core", ["--repeats", "0"], "--repeats=0: must be in [1, 1000]"),
    ("atcsim-bench-core", ["--pool-envs", "1,,64"], "--pool-envs=1,,64"),
    ("atcsim-bench-core", ["--cold-kb", "-1"], "--cold-kb=-1"),
]


def run(tool, args):
    return subprocess.run([str(TOOLS[tool]), *args], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("tool", sorted(TOOLS))
def test_help_prints_a_usage_and_exits_0(tool):
    done = run(tool, ["--help"])
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(tool + ":"), done.stdout
    assert "Usage: " + tool in done.stdout


@pytest.mark.parametrize("tool,args,says", BAD_ARGUMENTS)
def test_a_bad_argument_exits_2_naming_it(tool, args, says):
    done = run(tool, args)
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert says in done.stderr, done.stderr
    # Refused before any work: nothing measured, served or printed on stdout.
    assert done.stdout == ""


@pytest.mark.parametrize("tool,args,says", [
    ("atcsim-server", ["--bind", "nowhere://x"], "--bind=nowhere://x"),
    ("atcsim-echo", ["nowhere://x"], "ENDPOINT=nowhere://x: cannot bind"),
])
def test_an_endpoint_that_cannot_be_bound_exits_1_naming_it(tool, args, says):
    done = run(tool, args)
    assert done.returncode == 1, (done.returncode, done.stdout, done.stderr)
    assert says in done.stderr, done.stderr
    assert "ready" not in done.stdout

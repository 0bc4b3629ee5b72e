"""The package as `pip install .` makes it: imported from the environment, not the source tree,
with the server it built inside; and a build on a machine that lacks a build package stops with
one message naming it."""

import os
import pathlib
import subprocess
import sys

import pytest

import atcsim
from atcsim import LocalServer
from atcsim import local_server

REPO = pathlib.Path(__file__).resolve().parents[2]


def test_the_package_is_imported_from_the_environment():
    package = pathlib.Path(atcsim.__file__).resolve().parent
    assert REPO / "client_py" not in package.parents, package
    assert (package / "_proto" / "atcsim_pb2.py").is_file()
    assert (package / "_proto" / "PROTOC_VERSION").read_text().startswith("libprotoc")


def test_the_packaged_server_runs():
    binary = pathlib.Path(local_server._PACKAGED)
    assert binary.is_file() and os.access(binary, os.X_OK)
    server = LocalServer(binary=str(binary))
    try:
        with atcsim.vector_env("SA", 2, endpoint=server.endpoint, timeout_s=10) as venv:
            obs, _ = venv.reset(seed=0)
            assert obs.shape == (2, 15, 36)
    finally:
        assert server.stop() == 0


def test_the_embedded_default_is_the_packaged_server(monkeypatch):
    monkeypatch.delenv("ATCSIM_SERVER", raising=False)
    assert local_server.find_server_binary() == local_server._PACKAGED


@pytest.mark.parametrize("lack, define, env, named", [
    ("cppzmq", "CMAKE_DISABLE_FIND_PACKAGE_cppzmq=ON", {}, "libzmq3-dev cppzmq-dev"),
    ("a compiler", "ATCSIM_WERROR=ON", {"CXX": "/nonexistent/c++"}, "build-essential"),
])
def test_a_missing_build_package_is_named(tmp_path, lack, define, env, named):
    """A build on a machine without a library or a compiler: CMake's
    CMAKE_DISABLE_FIND_PACKAGE_<name> makes a library look absent, a CXX that does not exist
    the compiler."""
    run = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "--no-build-isolation",
         "-w", str(tmp_path / "wheel"), f"--config-settings=build-dir={tmp_path / 'build'}",
         f"--config-settings=cmake.define.{define}"],
        capture_output=True, text=True, timeout=300, env={**os.environ, **env})
    out = run.stdout + run.stderr
    assert run.returncode != 0
    assert f"sudo apt-get install {named}\n" in out, out[-3000:]
    assert not list(tmp_path.glob("wheel/*.whl"))


def test_the_atcsim_server_command_runs_the_packaged_server():
    command = pathlib.Path(sys.executable).parent / "atcsim-server"
    run = subprocess.run([str(command), "--help"], capture_output=True, text=True, timeout=30)
    assert run.returncode == 0 and "--bind" in run.stdout + run.stderr
    run = subprocess.run([str(command), "--threads", "0"], capture_output=True, text=True,
                         timeout=30)
    assert run.returncode == 2 and "--threads" in run.stderr

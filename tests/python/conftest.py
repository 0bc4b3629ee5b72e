"""Fixtures: real atcsim-server processes on loopback, built by the project's build."""

import os
import pathlib

import pytest

from atcsim import LocalServer

REPO = pathlib.Path(__file__).resolve().parents[2]
BUILD = pathlib.Path(os.environ.get("ATCSIM_BUILD_DIR", REPO / "build"))
SERVER_BIN = str(BUILD / "atcsim-server")
ENV_NAMES = ["SA", "PA", "PL5", "PL20", "RE"]


@pytest.fixture
def server_factory():
    """Starts atcsim-server processes on tcp://127.0.0.1:<free port>; stops them afterwards."""
    started = []

    def start(threads=1, extra_args=()):
        server = LocalServer(bind="tcp://127.0.0.1:0", threads=threads,
                             extra_args=list(extra_args), binary=SERVER_BIN)
        started.append(server)
        return server

    yield start
    for server in started:
        server.stop()


@pytest.fixture
def server(server_factory):
    """One server with default options."""
    return server_factory()

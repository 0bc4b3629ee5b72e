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


# A skip is a check that did not run, so the suite fails on any skip whose reason is not one of
# these: each names a fact about the machine that the check needs and CI may lack.
ALLOWED_SKIPS = (
    "needs CPUs 0 and 1",
    "the hard open-file limit",
    "one CPU: nothing to pin apart",
    "no /proc",
)
_unexpected_skips = []


def pytest_runtest_logreport(report):
    """Collects the skips whose reason is not on the allow-list."""
    if report.skipped and not hasattr(report, "wasxfail"):
        reason = str(report.longrepr[2] if isinstance(report.longrepr, tuple) else report.longrepr)
        reason = reason.removeprefix("Skipped: ")
        if not reason.startswith(ALLOWED_SKIPS):
            _unexpected_skips.append(f"{report.nodeid}: {reason}")


def pytest_sessionfinish(session, exitstatus):
    """Turns a run with an unexpected skip into a failed run."""
    if _unexpected_skips and exitstatus == 0:
        session.exitstatus = 1


def pytest_terminal_summary(terminalreporter):
    """Names each unexpected skip at the end of the run."""
    for line in _unexpected_skips:
        terminalreporter.write_line(f"UNEXPECTED SKIP (not on conftest.ALLOWED_SKIPS) {line}",
                                    red=True)

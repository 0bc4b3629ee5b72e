"""Starting a private atcsim-server process (the embedded default)."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import threading
from typing import Iterable, Optional, Sequence

# Where `pip install .` puts the server it builds.
_PACKAGED = os.path.join(os.path.dirname(__file__), "bin", "atcsim-server")
# The source tree's CMake build, for a client run from the repository without installing.
_REPO_BUILD = os.path.normpath(os.path.join(os.path.dirname(__file__), "..", "..", "build"))


def find_server_binary() -> str:
    """The atcsim-server to run: $ATCSIM_SERVER, the one installed with this package, the
    repository's build/, or the PATH."""
    candidates = [os.environ.get("ATCSIM_SERVER"), _PACKAGED,
                  os.path.join(_REPO_BUILD, "atcsim-server"), shutil.which("atcsim-server")]
    for path in candidates:
        if path and os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    raise FileNotFoundError(
        "atcsim-server not found: install the package with `pip install .` from the repository "
        "(which builds it), or set $ATCSIM_SERVER to a server binary")


class LocalServer:
    """An atcsim-server child process, stopped by ``stop()`` (SIGTERM, then SIGKILL), or by
    itself when this process exits without stopping it."""

    def __init__(self, bind: str | None = None, threads: int = 1, extra_args: Sequence[str] = (),
                 binary: str | None = None, ready_timeout_s: float = 30.0,
                 cpus: Optional[Iterable[int]] = None):
        """``cpus``: the CPUs every server thread runs on (``--cpus``; None: any). On a 2-core
        machine, cpus=[0] with the learner kept to CPU 1 (``os.sched_setaffinity``, or
        ``taskset``) pays for batches of tens of envs (docs/benchmarks.md)."""
        self._tmpdir = None
        if bind is None:
            # A local socket: private to this machine, no port to collide on.
            self._tmpdir = tempfile.mkdtemp(prefix="atcsim-")
            bind = f"ipc://{self._tmpdir}/server.sock"
        # --parent-pid: the server stops itself if this process is killed before stop().
        args = [binary or find_server_binary(), "--bind", bind, "--threads", str(threads),
                "--parent-pid", str(os.getpid())]
        if cpus is not None:
            args += ["--cpus", ",".join(str(int(c)) for c in sorted(set(cpus)))]
        args += list(extra_args)
        self.process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True)
        # The ready line's fields: endpoint, threads, protocol, open_files, cpus.
        self.ready_fields = self._wait_ready(ready_timeout_s)
        self.endpoint = self.ready_fields["endpoint"]
        # Keep draining stderr so a chatty server never blocks on a full pipe.
        self.stderr_lines: list[str] = []
        threading.Thread(target=self._drain, daemon=True).start()

    def _wait_ready(self, timeout_s: float) -> dict:
        result: list[str] = []

        def read():
            line = self.process.stdout.readline()
            result.append(line)

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        reader.join(timeout_s)
        line = result[0] if result else ""
        if "ready" not in line:
            self.stop()
            err = self.process.stderr.read() if self.process.stderr else ""
            raise RuntimeError(f"atcsim-server did not start: {line.strip()} {err.strip()}")
        return dict(part.split("=", 1) for part in line.split() if "=" in part)

    def _drain(self) -> None:
        for line in self.process.stderr:
            self.stderr_lines.append(line)

    def stop(self, timeout_s: float = 10.0) -> int:
        """Stops the server; returns its exit code."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self._tmpdir:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            self._tmpdir = None
        return self.process.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()


def main() -> None:
    """The `atcsim-server` command a pip install puts on the PATH: runs the packaged server with
    the given flags, in this process."""
    import sys
    if not os.access(_PACKAGED, os.X_OK):
        sys.exit(f"atcsim-server: this installation has no server at {_PACKAGED}; "
                 "reinstall the package with `pip install .` from the repository")
    os.execv(_PACKAGED, [_PACKAGED, *sys.argv[1:]])

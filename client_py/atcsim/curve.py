"""CURVE keys for a server started with ``--curve-secret`` and ``--authorized-clients``, in
libzmq's key-file format (a ``curve`` section with ``public-key`` and, in the secret file,
``secret-key``, each 40 characters of Z85).

    python -m atcsim.curve NAME [--dir DIR]   # writes DIR/NAME.key and DIR/NAME.key_secret

The server keeps its ``.key_secret``; each client's ``.key`` goes into the server's
``--authorized-clients`` directory. A client names the server's public key and its own key pair:
``curve=atcsim.CurveKeys.from_files("server.key", "learner.key_secret")`` for ``vector_env`` and
``parallel_env``, or the environment variables ATCSIM_CURVE_SERVER_KEY (the server's ``.key``
file) and ATCSIM_CURVE_CLIENT_KEY (the client's ``.key_secret`` file), which every connection
to a tcp:// endpoint then uses (private servers, on local sockets, need none).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from dataclasses import dataclass
from typing import Mapping, Optional, Tuple

import zmq

SERVER_KEY_ENV = "ATCSIM_CURVE_SERVER_KEY"
CLIENT_KEY_ENV = "ATCSIM_CURVE_CLIENT_KEY"
_KEY = re.compile(r'^\s+(public|secret)-key\s*=\s*"([^"]*)"')


def read_key_file(path: str) -> Tuple[str, Optional[str]]:
    """The (public, secret or None) Z85 keys of a key file; ValueError names what is wrong."""
    keys = {}
    section = None
    with open(path) as f:
        for line in f:
            if line.strip().startswith("#") or not line.strip():
                continue
            if not line[0].isspace():
                section = line.strip()
                continue
            m = _KEY.match(line)
            if section == "curve" and m:
                keys[m.group(1)] = m.group(2)
    for name, key in keys.items():
        if len(key) != 40:
            raise ValueError(f"{path}: {name}-key is not a key of 40 Z85 characters")
    if "public" not in keys:
        raise ValueError(f"{path}: no public-key in a curve section (libzmq's key-file format)")
    return keys["public"], keys.get("secret")


def write_key_pair(base: str) -> Tuple[str, str]:
    """Writes a new key pair to BASE.key (public) and BASE.key_secret (readable by its owner
    only); returns the two paths."""
    public, secret = (k.decode() for k in zmq.curve_keypair())
    head = "#   ****  atcsim CURVE key: libzmq's key-file format  ****\nmetadata\ncurve\n"
    with open(base + ".key", "w") as f:
        f.write(f'{head}    public-key = "{public}"\n')
    fd = os.open(base + ".key_secret", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(f'{head}    public-key = "{public}"\n    secret-key = "{secret}"\n')
    return base + ".key", base + ".key_secret"


@dataclass(frozen=True)
class CurveKeys:
    """What a client needs for a CURVE server: the server's public key and the client's own
    key pair, each as 40 characters of Z85."""
    server_public: str
    public: str
    secret: str

    @staticmethod
    def from_files(server_key: str, client_key_secret: str) -> "CurveKeys":
        """From the server's public key file and the client's secret key file."""
        server_public, _ = read_key_file(server_key)
        public, secret = read_key_file(client_key_secret)
        if secret is None:
            raise ValueError(f"{client_key_secret}: no secret-key (this is a public key file; "
                             "give the client's .key_secret)")
        return CurveKeys(server_public, public, secret)

    @staticmethod
    def from_env(environ: Mapping[str, str] = os.environ) -> Optional["CurveKeys"]:
        """From ATCSIM_CURVE_SERVER_KEY and ATCSIM_CURVE_CLIENT_KEY, or None if neither is
        set."""
        server, client = environ.get(SERVER_KEY_ENV), environ.get(CLIENT_KEY_ENV)
        if not server and not client:
            return None
        if not server or not client:
            raise ValueError(f"{SERVER_KEY_ENV} and {CLIENT_KEY_ENV} go together: set both")
        return CurveKeys.from_files(server, client)

    def apply(self, socket: zmq.Socket) -> None:
        """Sets the keys on a socket, before it connects."""
        socket.curve_serverkey = self.server_public.encode()
        socket.curve_publickey = self.public.encode()
        socket.curve_secretkey = self.secret.encode()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m atcsim.curve", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", help="the key pair's name: NAME.key and NAME.key_secret")
    p.add_argument("--dir", default=".", help="where to write them (default: here)")
    a = p.parse_args(argv)
    base = os.path.join(a.dir, a.name)
    if os.path.exists(base + ".key") or os.path.exists(base + ".key_secret"):
        raise SystemExit(f"{base}.key or .key_secret exists already; not overwritten")
    os.makedirs(a.dir, exist_ok=True)
    for path in write_key_pair(base):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Writes the fuzz targets' seed corpus (tests/fuzz/corpus) and the env config dictionary.

The corpus is checked in; this script says how it was made and remakes it after a protocol
change: .venv/bin/python tests/fuzz/make_seeds.py [--build build]
Each seed is a valid input or a near miss, so that the fuzzers start past the parsers' front
doors: requests a client sends in a session, each env's config, scenarios atcsim-baseline
exports, server command lines and env snapshots.
"""

import argparse
import json
import os
import struct
import subprocess
import tempfile

import numpy as np

import atcsim
from atcsim._proto import pb

HERE = os.path.dirname(os.path.abspath(__file__))
ENVS = ("SA", "PA", "PL5", "PL20", "RE")


def write(fuzzer: str, name: str, data: bytes) -> None:
    folder = os.path.join(HERE, "corpus", fuzzer)
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, name), "wb") as f:
        f.write(data)


def env_config(env: str, aircraft: int = 6, termination: str | None = None,
               **params) -> pb.EnvConfig:
    config = pb.EnvConfig(env=env, num_aircraft=aircraft, num_neighbours=2)
    if termination is not None:
        config.termination = termination
    for key, value in params.items():
        config.params[key.replace("__", ".")] = value
    return config


def request(request_id: int, **body) -> pb.Request:
    return pb.Request(protocol_version=2, request_id=request_id, **body)


def session(*records) -> bytes:
    """The request fuzzer's format: uint16 length + frame, uint16 length + payload or 0xFFFF."""
    out = b""
    for message, payload in records:
        frame = message.SerializeToString()
        out += struct.pack("<H", len(frame)) + frame
        out += struct.pack("<H", 0xFFFF) if payload is None else \
            struct.pack("<H", len(payload)) + payload
    return out


def request_seeds() -> None:
    config = env_config("SA", aircraft=6)
    make = request(1, make=pb.MakeRequest(config=config, num_envs=2, base_seed=3))
    zeros = np.zeros((2, 6, 2), np.float32).tobytes()
    turns = np.tile(np.array([1.0, -0.5], np.float32), (2, 6, 1)).tobytes()
    write("request", "hello", session((request(1, hello=pb.HelloRequest(client_name="c")), None)))
    write("request", "sa_session", session(
        (make, None),
        (request(2, reset=pb.ResetRequest(pool_id=1)), None),
        (request(3, step=pb.StepRequest(pool_id=1)), zeros),
        (request(4, step=pb.StepRequest(pool_id=1, env_ids=[1])), turns[:len(turns) // 2]),
        (request(5, policy=pb.PolicyRequest(pool_id=1, policy="mvp")), None),
        (request(6, stats=pb.StatsRequest()), None),
        (request(7, close=pb.CloseRequest(pool_id=1)), None)))
    pl5 = env_config("PL5", aircraft=4, termination="global")
    write("request", "pl5_scenario_set", session(
        (request(1, make=pb.MakeRequest(config=pl5, num_envs=1, seeds=[9])), None),
        (request(2, reset=pb.ResetRequest(pool_id=1, scenario_set="test",
                                          scenario_indices=[5])), None),
        (request(3, step=pb.StepRequest(pool_id=1)), np.ones((1, 4, 1), np.float32).tobytes()),
        (request(4, policy=pb.PolicyRequest(pool_id=1, policy="geometric")), None)))
    write("request", "re_with_state", session(
        (request(1, make=pb.MakeRequest(config=env_config("RE", aircraft=3), num_envs=1,
                                        with_state=True)), None),
        (request(2, reset=pb.ResetRequest(pool_id=1, env_ids=[0], seeds=[1])), None),
        (request(3, reply_slot=0, step=pb.StepRequest(pool_id=1)), b"\0" * 12),
        (request(4, step=pb.StepRequest(pool_id=1)), b"\0" * 12)))
    write("request", "bad_param", session(
        (request(1, make=pb.MakeRequest(config=env_config("SA", nope=1.0), num_envs=1)), None)))
    write("request", "step_without_pool",
          session((request(1, step=pb.StepRequest(pool_id=42)), b"\0" * 8)))
    write("request", "wrong_version", session((pb.Request(protocol_version=1, request_id=1,
                                                          stats=pb.StatsRequest()), None)))


def env_config_seeds() -> None:
    for env in ENVS:
        write("env_config", env.lower(), env_config(env).SerializeToString())
    write("env_config", "sa_params", env_config(
        "SA", aircraft=10, reward__individual=1.0, reward__priority=-0.2, priority_k=2,
        max_turn_deg=45.0, step_s=10.0).SerializeToString())
    write("env_config", "pa_global", pb.EnvConfig(
        env="PA", num_aircraft=5, termination="global").SerializeToString())
    write("env_config", "pl20_sector", env_config(
        "PL20", aircraft=8, scenario__sector_size_nm=60.0, min_turn_deg=2.0).SerializeToString())
    write("env_config", "unknown_param", env_config("SA", nope=1.0).SerializeToString())


def scenario_seeds(build: str) -> None:
    head_on = {"format": "atcsim.scenario.v1", "seed": 0, "sector_size_nm": 120.0,
               "aircraft": [{"x": -30.0, "y": 0.0, "exit_x": 60.0, "exit_y": 0.0, "speed_kt": 450},
                            {"x": 30.0, "y": 0.0, "exit_x": -60.0, "exit_y": 0.0,
                             "speed_kt": 450}]}
    write("scenario_json", "head_on", json.dumps(head_on).encode())
    near_exit = json.loads(json.dumps(head_on))
    near_exit["aircraft"][0]["exit_x"] = -28.0
    write("scenario_json", "starts_at_its_exit", json.dumps(near_exit).encode())
    write("scenario_json", "not_an_object", b"[1, 2, 3]")
    with tempfile.TemporaryDirectory() as tmp:
        for m in (2, 6, 15):
            path = os.path.join(tmp, f"{m}.json")
            subprocess.run([os.path.join(build, "atcsim-baseline"), "--aircraft", str(m),
                            "--scenarios", "1", "--export", path], check=True,
                           capture_output=True)
            with open(path, "rb") as f:
                write("scenario_json", f"test_set_m{m}", f.read())


def server_flags_seeds() -> None:
    lines = {
        "defaults": [],
        "threads_and_caps": ["--threads", "2", "--max-aircraft=50", "--idle-timeout-s", "1.5"],
        "insecure_bind": ["--bind", "tcp://0.0.0.0:5555", "--insecure"],
        "curve": ["--bind=tcp://[::1]:7", "--curve-secret", "s", "--authorized-clients", "d"],
        "cpus": ["--cpus", "0-1,3", "--parent-pid", "12"],
        "out_of_range": ["--max-queued-requests", "0", "--log-lines-per-s=inf"],
        "unknown": ["--nope", "1"],
    }
    for name, args in lines.items():
        write("server_flags", name, b"\0".join(a.encode() for a in args))


def state_seeds() -> None:
    """Snapshots of the state fuzzer's config (tests/fuzz/state_fuzzer.cc's SeedConfig), each
    behind the flag byte 0: never reset, just reset, with turns in flight, and ended; and near
    misses: another format version and another config."""
    config = {"env": "SA", "num_aircraft": 4, "num_neighbours": 2, "pilot_delay_steps": 1,
              "sim.turn_rate_deg_s": 3}
    with atcsim.vector_env(config, 1, seed=3) as venv, \
            atcsim.vector_env(dict(config, **{"reward.drift": -0.3}), 1) as other:
        write("state", "never_reset", b"\0" + venv.get_state()[0])
        venv.reset()
        write("state", "reset", b"\0" + venv.get_state()[0])
        turns = np.full((1, 4, 2), 0.5, np.float32)
        for _ in range(6):
            venv.step(turns)
        write("state", "turns_in_flight", b"\0" + venv.get_state()[0])
        mid = bytearray(venv.get_state()[0])
        mid[8 + 16] = 2  # the format version, after the tag
        write("state", "version_2", b"\0" + bytes(mid))
        while not venv.step(venv.no_action())[4]["episodes"]:
            pass
        write("state", "ended", b"\0" + venv.get_state()[0])
        other.reset()
        write("state", "other_config", b"\0" + other.get_state()[0])


def env_config_dictionary() -> None:
    """Every param name the env config takes, so the fuzzer tries them by name."""
    names, choices = set(), set(ENVS) | {"individual", "global"}
    with atcsim.LocalServer() as server, atcsim.Connection(server.endpoint) as conn:
        for env in ENVS:
            made = conn.call("make", pb.MakeRequest(config=pb.EnvConfig(env=env), num_envs=1))
            names |= set(made.spec.resolved_params)
            conn.call("close", pb.CloseRequest(pool_id=made.pool_id))
    with open(os.path.join(HERE, "env_config.dict"), "w") as f:
        f.write("# Param names and choices of the env config (tests/fuzz/make_seeds.py).\n")
        for word in sorted(names | choices):
            f.write(json.dumps(word) + "\n")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--build", default="build", help="the build with atcsim-baseline")
    a = p.parse_args()
    request_seeds()
    env_config_seeds()
    scenario_seeds(a.build)
    server_flags_seeds()
    state_seeds()
    env_config_dictionary()


if __name__ == "__main__":
    main()

"""Whether the server at an endpoint keeps the atcsim.v2 contract: a compliance suite in the spirit
of dm_env_rpc's, for any atcsim server (a deployed image, a remote host, another implementation).

    python -m atcsim.compliance tcp://host:5555        # a line a check; exit status 1 on a failure

Each check speaks only the protocol, through the client's own ``Connection`` and ``RemotePool``,
and closes every pool it makes, so it can run against a server that others use. It relies on no
flag of the server: caps come from the server's hello. ``tests/python/test_compliance.py`` runs
every check against the build's server, so the suite itself is tested.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from dataclasses import dataclass
from typing import Callable, Dict, Iterator, List, Optional, Sequence

import numpy as np

from atcsim._proto import pb
from atcsim.connection import PROTOCOL_VERSION, Connection
from atcsim.errors import AtcsimError
from atcsim.remote_pool import Batch, RemotePool, endpoint_is_local
from atcsim.spec import config_to_proto

# The envs every v2 server serves.
REQUIRED_ENVS = ("SA", "PA", "PL5", "PL20", "RE")
# The arrays of a batch that a seeded pool must reproduce bit for bit.
BATCH_ARRAYS = ("obs", "reward", "terminated", "truncated", "active", "present", "autoreset")


class ComplianceError(AssertionError):
    """A server broke the contract; the message says where."""


def require(condition: bool, what: str) -> None:
    """Raises ComplianceError(what) unless ``condition``."""
    if not condition:
        raise ComplianceError(what)


def expect_refusal(call: Callable[[], object], code: str, field: Optional[str], what: str) -> None:
    """``call`` must raise AtcsimError with ``code`` and, given one, ``field``."""
    try:
        call()
    except AtcsimError as error:
        require(error.code == code and (field is None or error.field == field),
                f"{what}: got {error.code} about {error.field!r} ({error.message}), expected "
                f"{code} about {field!r}")
        return
    raise ComplianceError(f"{what}: the server accepted it, expected {code}")


class Session:
    """Connections and pools of one check; closes them all at the end, errors or not."""

    def __init__(self, endpoint: str, timeout_s: float):
        self.endpoint = endpoint
        self.timeout_s = timeout_s
        self._connections: List[Connection] = []
        self._pools: List[RemotePool] = []

    def connection(self) -> Connection:
        """A fresh connection (a client identity of its own)."""
        conn = Connection(self.endpoint, timeout_s=self.timeout_s)
        self._connections.append(conn)
        return conn

    def pool(self, conn: Connection, config, num_envs: int, **kwargs) -> RemotePool:
        """A pool on ``conn``, closed with the session."""
        pool = RemotePool(conn, config, num_envs, **kwargs)
        self._pools.append(pool)
        return pool

    def close_pool(self, pool: RemotePool) -> None:
        """Closes a pool, waiting no longer for the reply than for any other."""
        pool.close(timeout_s=self.timeout_s)

    def close(self) -> None:
        """Closes every pool (ignoring errors: the server may be what failed) and connection."""
        for pool in self._pools:
            with contextlib.suppress(Exception):
                self.close_pool(pool)
        for conn in self._connections:
            conn.close()


def hello(conn: Connection) -> "pb.HelloResponse":
    """The server's hello on ``conn``."""
    return conn.call("hello", pb.HelloRequest(client_name="atcsim.compliance"))


def random_actions(pool: RemotePool, rng: np.random.Generator, num_envs: Optional[int] = None):
    """Actions drawn inside the spec's bounds, shaped [envs, agents, action_dim]."""
    s = pool.spec
    shape = (pool.num_envs if num_envs is None else num_envs, s.num_agents, s.action_dim)
    return rng.uniform(s.action_low, s.action_high, shape).astype(np.float32)


def copy_batch(batch: Batch) -> Dict[str, np.ndarray]:
    """The batch's arrays, copied out of whatever buffer or slot they view."""
    return {name: np.array(getattr(batch, name)) for name in BATCH_ARRAYS}


def same_bits(a: Dict[str, np.ndarray], b: Dict[str, np.ndarray]) -> bool:
    """Whether two copied batches hold the same dtypes, shapes and bytes."""
    return all(a[k].dtype == b[k].dtype and a[k].shape == b[k].shape
               and a[k].tobytes() == b[k].tobytes() for k in BATCH_ARRAYS)


def twin_pools(session: Session):
    """Two pools of one seed on one new connection, reset: what a refused request must leave
    alike. Returns the connection, both pools and all-zero actions for either."""
    conn = session.connection()
    config = {"env": "SA", "num_aircraft": 5}
    a, b = (session.pool(conn, config, 2, seeds=[4, 5], shared_memory=False) for _ in range(2))
    a.reset(), b.reset()
    return conn, a, b, np.zeros((2, 5, a.spec.action_dim), np.float32)


def send_step(conn: Connection, pool_id: int, actions, env_ids: Sequence[int] = (),
              reply_slot: Optional[int] = None) -> int:
    """Sends a step of pool ``pool_id`` with ``actions`` as float32 bytes, whatever is wrong with
    their size or ids (the client's own step path would refuse some of those before sending);
    returns the request id."""
    raw = np.ascontiguousarray(actions, dtype="<f4").tobytes()
    return conn.send("step", pb.StepRequest(pool_id=pool_id, env_ids=list(env_ids)),
                     reply_slot=reply_slot, payload=raw)


def require_twins_agree(a: RemotePool, b: RemotePool, actions, refused: str) -> None:
    """Steps both twins three times; each step must give the same bits in both."""
    for k in range(3):
        after_a, after_b = copy_batch(a.step(actions)), copy_batch(b.step(actions))
        require(same_bits(after_a, after_b), f"after the refusals, step {k} differs from the "
                f"twin pool's: a refused {refused} changed the pool")


CHECKS: Dict[str, Callable[[Session], None]] = {}


def check(fn: Callable[[Session], None]) -> Callable[[Session], None]:
    """Registers a check under its name, in the order of this file."""
    CHECKS[fn.__name__] = fn
    return fn


@check
def hello_declares_the_protocol_envs_and_caps(session: Session) -> None:
    h = hello(session.connection())
    require(h.protocol_version == PROTOCOL_VERSION,
            f"hello: protocol_version {h.protocol_version}, expected {PROTOCOL_VERSION}")
    require(bool(h.server_version), "hello: no server_version")
    missing = [e for e in REQUIRED_ENVS if e not in h.env_names]
    require(not missing, f"hello: env_names {list(h.env_names)} lack {missing}")
    require(h.max_envs_per_pool >= 1 and h.max_aircraft >= 2 and h.max_request_bytes >= 1024,
            f"hello: caps too small to serve anything ({h.max_envs_per_pool} envs, "
            f"{h.max_aircraft} aircraft, {h.max_request_bytes} bytes)")


@check
def every_reply_carries_its_request_id(session: Session) -> None:
    conn = session.connection()
    sent = {conn.send("stats", pb.StatsRequest()): "OK",
            send_step(conn, 2**63, np.zeros(1, np.float32)): "NOT_FOUND",
            conn.send("hello", pb.HelloRequest()): "OK"}
    seen = {}
    for _ in sent:
        response = conn.recv_raw()
        seen[response.request_id] = pb.StatusCode.Name(response.status.code)
    require(seen == sent, f"three requests in flight: replies {seen}, expected {sent}")


@check
def protocol_errors_get_an_error_reply(session: Session) -> None:
    conn = session.connection()
    wrong = pb.Request(protocol_version=PROTOCOL_VERSION + 1, request_id=7)
    wrong.hello.SetInParent()
    conn.send_raw(wrong.SerializeToString())
    r = conn.recv_raw()
    require(r.request_id == 7 and r.status.code == pb.PROTOCOL
            and r.status.field == "protocol_version",
            f"a wrong protocol version: reply {r.request_id} {pb.StatusCode.Name(r.status.code)} "
            f"about {r.status.field!r}, expected 7 PROTOCOL about 'protocol_version'")
    conn.send_raw(b"\xff\xfe not protobuf \x00")
    r = conn.recv_raw()
    require(r.status.code == pb.PROTOCOL,
            f"undecodable bytes: {pb.StatusCode.Name(r.status.code)}, expected PROTOCOL")
    empty = pb.Request(protocol_version=PROTOCOL_VERSION, request_id=8)
    conn.send_raw(empty.SerializeToString())
    r = conn.recv_raw()
    require(r.request_id == 8 and r.status.code == pb.PROTOCOL,
            f"a request with no body: {pb.StatusCode.Name(r.status.code)}, expected PROTOCOL")
    bare = pb.Request(protocol_version=PROTOCOL_VERSION, request_id=9)
    bare.step.pool_id = 1
    conn.send_raw(bare.SerializeToString())
    r = conn.recv_raw()
    require(r.request_id == 9 and r.status.code == pb.PROTOCOL and r.status.field == "actions",
            f"a step without its actions frame: {pb.StatusCode.Name(r.status.code)} about "
            f"{r.status.field!r}, expected PROTOCOL about 'actions'")
    extra = pb.Request(protocol_version=PROTOCOL_VERSION, request_id=10)
    extra.hello.SetInParent()
    conn.send_raw(extra.SerializeToString(), b"\x00" * 8)
    r = conn.recv_raw()
    require(r.request_id == 10 and r.status.code == pb.PROTOCOL,
            f"a hello with a second frame: {pb.StatusCode.Name(r.status.code)}, expected PROTOCOL")
    hello(conn)  # the connection still serves


@check
def oversized_requests_are_refused_unread(session: Session) -> None:
    conn = session.connection()
    limit = hello(conn).max_request_bytes
    conn.send_raw(b"\x00" * (limit + 1))
    r = conn.recv_raw()
    require(r.status.code == pb.RESOURCE_EXHAUSTED,
            f"a request of {limit + 1} bytes (limit {limit}): "
            f"{pb.StatusCode.Name(r.status.code)}, expected RESOURCE_EXHAUSTED")
    hello(conn)


@check
def every_env_declares_a_consistent_spec(session: Session) -> None:
    conn = session.connection()
    for env in REQUIRED_ENVS:
        pool = session.pool(conn, {"env": env, "num_aircraft": 5}, 1)
        s = pool.spec
        require(s.env == env and s.num_agents == 5, f"{env}: spec of {s.env} with "
                f"{s.num_agents} agents, expected {env} with 5")
        require(s.obs_dim == len(s.features) > 0, f"{env}: obs_dim {s.obs_dim} but "
                f"{len(s.features)} features")
        require(s.action_dim == len(s.action_names) > 0, f"{env}: action_dim {s.action_dim} "
                f"but {len(s.action_names)} action names")
        require(s.action_low < s.action_high, f"{env}: action bounds [{s.action_low}, "
                f"{s.action_high}]")
        require(s.max_steps > 0 and s.step_s > 0, f"{env}: max_steps {s.max_steps}, step_s "
                f"{s.step_s}")
        require(s.termination in ("individual", "global"), f"{env}: termination "
                f"{s.termination!r}")
        require(s.params.get("scenario.num_aircraft") == 5, f"{env}: resolved params say "
                f"{s.params.get('scenario.num_aircraft')} aircraft, expected 5")
        session.close_pool(pool)


@check
def batches_have_the_specs_shapes(session: Session) -> None:
    pool = session.pool(session.connection(), {"env": "SA", "num_aircraft": 6,
                                               "num_neighbours": 3}, 3, base_seed=1)
    s, rng = pool.spec, np.random.default_rng(0)
    for batch in [pool.reset()] + [pool.step(random_actions(pool, rng)) for _ in range(3)]:
        shapes = {"obs": ((3, 6, s.obs_dim), np.float32), "reward": ((3, 6), np.float32),
                  "terminated": ((3, 6), np.bool_), "truncated": ((3, 6), np.bool_),
                  "active": ((3, 6), np.bool_), "present": ((3, 6), np.bool_),
                  "autoreset": ((3,), np.bool_)}
        for name, (shape, dtype) in shapes.items():
            a = getattr(batch, name)
            require(a.shape == shape and a.dtype == dtype,
                    f"{name}: {a.dtype}{list(a.shape)}, expected {np.dtype(dtype)}{list(shape)}")
        require(list(batch.env_ids) == [0, 1, 2], f"env_ids {list(batch.env_ids)}")
        require(bool(np.isfinite(batch.obs).all() and np.isfinite(batch.reward).all()),
                "non-finite observations or rewards")
        require(not (batch.obs[~batch.active] != 0).any(), "an inactive slot observes something")


@check
def same_seeds_give_the_same_bits_on_every_transport(session: Session) -> None:
    conn = session.connection()
    config = {"env": "PA", "num_aircraft": 8}
    transports = {"socket": {"shared_memory": False}}
    if endpoint_is_local(session.endpoint):
        transports["shared memory"] = {}  # the default where it works
    pools = {name: session.pool(conn, config, 4, seeds=[11, 12, 13, 14], **kw)
             for name, kw in transports.items()}
    other = session.pool(conn, config, 4, seeds=[21, 22, 23, 24], shared_memory=False)
    twin = session.pool(session.connection(), config, 4, seeds=[11, 12, 13, 14],
                        shared_memory=False)  # on a connection of its own
    pools["another connection"] = twin
    rng = np.random.default_rng(3)
    runs = {name: [copy_batch(p.reset())] for name, p in pools.items()}
    require(not np.array_equal(other.reset().obs, runs["socket"][0]["obs"]),
            "other seeds gave the same first observations")
    for _ in range(12):
        actions = random_actions(other, rng)
        for name, p in pools.items():
            runs[name].append(copy_batch(p.step(actions)))
    for name, run in runs.items():
        for k, (a, b) in enumerate(zip(run, runs["socket"])):
            require(same_bits(a, b), f"{name!r} differs from the socket at call {k}")


@check
def refused_steps_change_nothing(session: Session) -> None:
    conn, a, b, good = twin_pools(session)
    bad_value = good.copy()
    bad_value[1, 3, -1] = np.nan
    out_of_bounds = good.copy()
    out_of_bounds[0, 0, 0] = a.spec.action_high * 2
    name = a.spec.action_names[-1]

    def step_raw(actions, env_ids=()):
        return conn.recv(send_step(conn, a.pool_id, actions, env_ids))

    expect_refusal(lambda: step_raw(good[:, :4]), "INVALID_ARGUMENT", "actions",
                   "actions of the wrong size")
    expect_refusal(lambda: step_raw(good.astype(np.float64).view(np.float32)),
                   "INVALID_ARGUMENT", "actions", "float64 actions (twice the bytes)")
    expect_refusal(lambda: step_raw(bad_value), "INVALID_ARGUMENT", f"actions[1][3].{name}",
                   "a NaN action")
    expect_refusal(lambda: step_raw(out_of_bounds), "INVALID_ARGUMENT", None,
                   "an action out of bounds")
    expect_refusal(lambda: step_raw(good[:1], env_ids=[2]), "NOT_FOUND", "env_ids[0]",
                   "an env id past the pool")
    expect_refusal(lambda: step_raw(good, env_ids=[1, 1]), "INVALID_ARGUMENT", "env_ids[1]",
                   "an env id given twice")
    require_twins_agree(a, b, good, "step")


@check
def refused_resets_change_nothing(session: Session) -> None:
    conn, a, b, good = twin_pools(session)
    a.step(good), b.step(good)  # mid-episode, so that a reset would show

    def reset_raw(**fields):
        return conn.call("reset", pb.ResetRequest(pool_id=a.pool_id, **fields))

    for fields, code, field, what in [
            (dict(seeds=[1]), "INVALID_ARGUMENT", "seeds.size", "one seed for two envs"),
            (dict(env_ids=[0, 2]), "NOT_FOUND", "env_ids[1]", "an env id past the pool"),
            (dict(scenario_set="holdout", scenario_indices=[0, 1]), "INVALID_ARGUMENT",
             "scenario_set", "an unknown scenario set"),
            (dict(scenario_set="test", scenario_indices=[0]), "INVALID_ARGUMENT",
             "scenario_indices.size", "one scenario index for two envs"),
            (dict(scenario_indices=[0, 1]), "INVALID_ARGUMENT", "scenario_indices",
             "scenario indices without a set"),
            (dict(seeds=[1, 2], scenario_set="test", scenario_indices=[0, 1]),
             "INVALID_ARGUMENT", "seeds", "seeds and a scenario set")]:
        expect_refusal(lambda: reset_raw(**fields), code, field, what)
    require_twins_agree(a, b, good, "reset")


@check
def bad_reply_slots_are_refused(session: Session) -> None:
    conn, a, b, good = twin_pools(session)  # pools made without reply slots

    def with_slot(kind, message, slot):
        return lambda: conn.recv(conn.send(kind, message, reply_slot=slot))

    # A close among them: refused, it must leave the pool open (the twins step on below).
    for kind, message in [("hello", pb.HelloRequest()), ("stats", pb.StatsRequest()),
                          ("close", pb.CloseRequest(pool_id=a.pool_id))]:
        expect_refusal(with_slot(kind, message, 0), "INVALID_ARGUMENT", "reply_slot",
                       f"a reply slot on a {kind} request")
    expect_refusal(with_slot("reset", pb.ResetRequest(pool_id=a.pool_id), 0),
                   "INVALID_ARGUMENT", "reply_slot", "a reset naming a slot of a pool without any")
    expect_refusal(lambda: conn.recv(send_step(conn, a.pool_id, good, reply_slot=0)),
                   "INVALID_ARGUMENT", "reply_slot", "a step naming a slot of a pool without any")
    if "shared_memory" in hello(conn).capabilities:
        # Made by hand: nothing here maps the object, so the client may be on another machine.
        make = pb.MakeRequest(config=config_to_proto({"env": "SA", "num_aircraft": 3}),
                              num_envs=1, shared_memory_slots=2)
        try:
            pool_id = conn.call("make", make).pool_id
        except AtcsimError as error:  # no room on the server's machine: nothing to check
            require(error.code in ("RESOURCE_EXHAUSTED", "UNAVAILABLE")
                    and error.field == "make.shared_memory_slots",
                    f"a pool of 2 reply slots: {error.code} about {error.field!r} "
                    f"({error.message})")
        else:
            try:
                expect_refusal(with_slot("reset", pb.ResetRequest(pool_id=pool_id), 2),
                               "INVALID_ARGUMENT", "reply_slot", "slot 2 of a pool of 2 slots")
                conn.call("reset", pb.ResetRequest(pool_id=pool_id))  # and without one it works
            finally:  # as Session.close: a failing close must not hide what failed before
                with contextlib.suppress(Exception):
                    conn.call("close", pb.CloseRequest(pool_id=pool_id))
    require_twins_agree(a, b, good, "reply slot")


@check
def pools_belong_to_their_client_and_close(session: Session) -> None:
    mine, theirs = session.connection(), session.connection()
    pool = session.pool(mine, {"env": "SA", "num_aircraft": 4}, 1, shared_memory=False)
    pool.reset()
    expect_refusal(lambda: theirs.call("reset", pb.ResetRequest(pool_id=pool.pool_id)),
                   "NOT_FOUND", "pool_id", "another client's pool")
    expect_refusal(lambda: theirs.call("close", pb.CloseRequest(pool_id=pool.pool_id)),
                   "NOT_FOUND", "pool_id", "closing another client's pool")
    pool.step(np.zeros((1, 4, pool.spec.action_dim), np.float32))  # still the owner's
    session.close_pool(pool)
    expect_refusal(lambda: mine.call("reset", pb.ResetRequest(pool_id=pool.pool_id)),
                   "NOT_FOUND", "pool_id", "a closed pool")


@check
def finished_episodes_autoreset_on_the_next_step(session: Session) -> None:
    conn = session.connection()
    probe = session.pool(conn, {"env": "SA", "num_aircraft": 3}, 1, shared_memory=False)
    step_s = probe.spec.step_s
    session.close_pool(probe)
    config = {"env": "SA", "num_aircraft": 3, "max_time_s": 3 * step_s}  # 3-step episodes
    pool, twin = (session.pool(conn, config, 1, seeds=[9], shared_memory=False)
                  for _ in range(2))
    pool.reset(), twin.reset()
    still = np.zeros((1, 3, pool.spec.action_dim), np.float32)
    turn = np.full_like(still, pool.spec.action_high)
    for k in range(3):
        last = pool.step(still)
        twin.step(still)
    require(bool(last.truncated[0][last.active[0]].all()) and not last.autoreset[0],
            "the step at max_time_s did not truncate every active agent")
    ended = [e for e in last.episodes if not e["closed_by_autoreset"]]
    require(len(ended) == 1 and ended[0]["steps"] == 3 and ended[0]["truncated"],
            f"the ending step's episodes: {last.episodes}")
    # The next step starts a new episode and ignores its action: the twin, given no action,
    # must see the same bits, then and on the step after.
    fresh, twin_fresh = copy_batch(pool.step(turn)), copy_batch(twin.step(still))
    require(bool(fresh["autoreset"][0]) and bool(fresh["active"][0].all())
            and not fresh["reward"].any(), "the step after the end did not autoreset")
    require(same_bits(fresh, twin_fresh), "the autoreset step executed its action")
    require(same_bits(copy_batch(pool.step(still)), copy_batch(twin.step(still))),
            "the episodes after the autoreset differ")


@check
def caps_and_bad_configs_are_refused(session: Session) -> None:
    conn = session.connection()
    h = hello(conn)

    def make(config, num_envs=1):
        return session.pool(conn, config, num_envs, shared_memory=False)

    expect_refusal(lambda: make({"env": "SA", "num_aircraft": 2}, h.max_envs_per_pool + 1),
                   "RESOURCE_EXHAUSTED", "make.num_envs", "more envs than max_envs_per_pool")
    expect_refusal(lambda: make({"env": "SA", "num_aircraft": h.max_aircraft + 1}),
                   "RESOURCE_EXHAUSTED", "scenario.num_aircraft", "more aircraft than max_aircraft")
    expect_refusal(lambda: make({"env": "NO_SUCH_ENV"}), "NOT_FOUND", "env", "an unknown env")
    expect_refusal(lambda: make({"env": "SA", "num_neighbours": 0}), "INVALID_ARGUMENT",
                   "num_neighbours", "no neighbours")
    expect_refusal(lambda: make({"env": "SA", "reward.drift": float("nan")}), "INVALID_ARGUMENT",
                   "reward.drift", "a NaN reward weight")
    expect_refusal(lambda: make({"env": "SA", "no_such_param": 1}), "NOT_FOUND",
                   "params.no_such_param", "an unknown parameter")
    make({"env": "SA", "num_aircraft": 3}).reset()  # and a good one still works


@check
def server_policies_act_within_bounds_and_change_nothing(session: Session) -> None:
    conn, a, b, zeros = twin_pools(session)
    policies = list(hello(conn).policies)
    for name in policies:
        actions = a.policy_actions(name)
        s = a.spec
        require(actions.shape == (2, s.num_agents, s.action_dim) and actions.dtype == np.float32,
                f"policy {name}: actions of shape {actions.shape} and {actions.dtype}, expected "
                f"{(2, s.num_agents, s.action_dim)} float32")
        require(bool(((actions >= s.action_low) & (actions <= s.action_high)).all()),
                f"policy {name}: actions outside [{s.action_low}, {s.action_high}]")
        require(np.array_equal(a.policy_actions(name, [1]), actions[1:]),
                f"policy {name}: env 1's actions differ when asked for alone")
    if policies:
        expect_refusal(lambda: a.policy_actions(" no such policy "), "NOT_FOUND", "policy",
                       "an unknown policy")
    require_twins_agree(a, b, zeros, "policy request")


@check
def snapshots_restore_envs_exactly_and_bad_ones_change_nothing(session: Session) -> None:
    conn, a, b, zeros = twin_pools(session)
    if "snapshots" not in hello(conn).capabilities:
        return  # an optional capability
    rng = np.random.default_rng(2)
    for _ in range(3):
        actions = random_actions(a, rng)
        a.step(actions), b.step(actions)
    states = a.get_state()
    require(len(states) == 2, f"get_state: {len(states)} snapshots for 2 envs")
    ahead = [copy_batch(a.step(random_actions(a, np.random.default_rng(k)))) for k in range(3)]
    a.set_state(states)
    for k, before in enumerate(ahead):
        require(same_bits(copy_batch(a.step(random_actions(a, np.random.default_rng(k)))), before),
                f"after set_state, step {k} differs from the one after get_state")
    a.set_state(states)
    damaged = bytearray(states[1])
    damaged[len(damaged) // 2] ^= 1
    expect_refusal(lambda: a.set_state([states[0], bytes(damaged)]), "INVALID_ARGUMENT",
                   "states[1]", "a damaged snapshot")
    expect_refusal(lambda: a.set_state(states[:1]), "INVALID_ARGUMENT", "states.size",
                   "one snapshot for two envs")
    require_twins_agree(a, b, zeros, "set_state")


@dataclass
class Outcome:
    """One check's result."""
    name: str
    passed: bool
    detail: str  # empty, or what was wrong
    seconds: float


@contextlib.contextmanager
def open_session(endpoint: str, timeout_s: float = 30.0) -> Iterator[Session]:
    """A session whose pools and connections close when it ends."""
    s = Session(endpoint, timeout_s)
    try:
        yield s
    finally:
        s.close()


def run(endpoint: str, names: Optional[Sequence[str]] = None,
        timeout_s: float = 30.0) -> List[Outcome]:
    """Runs the named checks (all, in order, by default) against ``endpoint``."""
    unknown = sorted(set(names or ()) - set(CHECKS))
    if unknown:
        raise ValueError(f"unknown checks {unknown}; known: {list(CHECKS)}")
    outcomes = []
    for name in names or list(CHECKS):
        start = time.perf_counter()
        try:
            with open_session(endpoint, timeout_s) as s:
                CHECKS[name](s)
            outcomes.append(Outcome(name, True, "", time.perf_counter() - start))
        except Exception as error:  # whatever a broken server provokes is that check's failure
            detail = str(error) if isinstance(error, (ComplianceError, AtcsimError)) else (
                f"{type(error).__name__}: {error}")
            outcomes.append(Outcome(name, False, detail, time.perf_counter() - start))
    return outcomes


def main(argv: Optional[Sequence[str]] = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m atcsim.compliance",
        description="Checks that the atcsim server at ENDPOINT keeps the atcsim.v2 protocol.")
    parser.add_argument("endpoint", help="e.g. tcp://127.0.0.1:5555")
    parser.add_argument("--check", action="append", choices=list(CHECKS),
                        help="run only this check (repeatable)")
    parser.add_argument("--timeout-s", type=float, default=30.0,
                        help="how long to wait for any one reply")
    args = parser.parse_args(argv)
    outcomes = run(args.endpoint, args.check, args.timeout_s)
    for o in outcomes:
        print(f"{'PASS' if o.passed else 'FAIL'}  {o.name}  ({o.seconds:.2f} s)"
              + (f"\n      {o.detail}" if o.detail else ""))
    failed = sum(not o.passed for o in outcomes)
    print(f"{len(outcomes) - failed} of {len(outcomes)} checks passed against {args.endpoint}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

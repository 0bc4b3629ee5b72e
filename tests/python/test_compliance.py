"""The compliance suite (atcsim.compliance): every check passes against the real server, and
each fails against a server that breaks the rule it checks, made here by a proxy that rewrites
the real server's replies on their way back."""

import subprocess
import sys
import threading

import numpy as np
import pytest
import zmq

from atcsim import compliance
from atcsim._proto import pb

from conftest import BUILD, REPO


class TamperingProxy:
    """A ROUTER in front of a server: one DEALER to the server per client identity (so the server
    still tells clients apart), each reply passed through ``tamper(response, blob)``: its first
    frame parsed, and its second (a bytearray, or None) to change in place."""

    def __init__(self, backend, tamper):
        self._context = zmq.Context()
        self._front = self._context.socket(zmq.ROUTER)
        self._front.setsockopt(zmq.LINGER, 0)
        self._front.bind("tcp://127.0.0.1:*")
        self.endpoint = self._front.getsockopt_string(zmq.LAST_ENDPOINT)
        self._backend, self._tamper = backend, tamper
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()

    def _serve(self):
        poller = zmq.Poller()
        poller.register(self._front, zmq.POLLIN)
        dealers, identity_of = {}, {}
        while not self._stop.is_set():
            for sock, _ in poller.poll(50):
                if sock is self._front:
                    identity, *frames = sock.recv_multipart()
                    if identity not in dealers:
                        dealer = dealers[identity] = self._context.socket(zmq.DEALER)
                        dealer.setsockopt(zmq.LINGER, 0)
                        dealer.connect(self._backend)
                        identity_of[dealer] = identity
                        poller.register(dealer, zmq.POLLIN)
                    dealers[identity].send_multipart(frames)
                else:
                    head, *rest = sock.recv_multipart()
                    response = pb.Response()
                    response.ParseFromString(head)
                    blob = bytearray(rest[0]) if rest else None
                    self._tamper(response, blob)
                    self._front.send_multipart(
                        [identity_of[sock], response.SerializeToString()] +
                        ([] if blob is None else [bytes(blob)]))
        for dealer in dealers.values():
            dealer.close()

    def close(self):
        self._stop.set()
        self._thread.join()
        self._front.close()
        self._context.term()


def no_change(response, blob):
    pass


def hello_of_another_version(response, blob):
    if response.HasField("hello"):
        response.hello.protocol_version += 1


def shifted_request_ids(response, blob):
    response.request_id += 1000


def protocol_errors_as_invalid_arguments(response, blob):
    if response.status.code == pb.PROTOCOL:
        response.status.code = pb.INVALID_ARGUMENT


def exhausted_as_ok(response, blob):
    if response.status.code == pb.RESOURCE_EXHAUSTED:
        response.status.code = pb.OK


def one_feature_too_many(response, blob):
    if response.HasField("make"):
        response.make.spec.obs_dim += 1


def one_agent_too_many(response, blob):
    if response.HasField("make"):
        response.make.spec.num_agents += 1


class EveryOtherStepNudged:
    """The first byte of the blob of every other step reply on the socket: of one of two twin
    pools stepped in turn, as if a refused request had changed that pool."""

    def __init__(self):
        self.steps = 0

    def __call__(self, response, blob):
        if response.HasField("step") and blob:
            self.steps += 1
            if self.steps % 2:
                blob[0] ^= 1


def refusals_as_ok(response, blob):
    if response.status.code in (pb.INVALID_ARGUMENT, pb.NOT_FOUND):
        response.status.Clear()


def episodes_dropped(response, blob):
    if response.HasField("step"):
        del response.step.episodes[:]


def policy_actions_out_of_bounds(response, blob):
    """The first action of every policy reply set to 2, past the bound of 1."""
    if response.HasField("policy") and blob:
        blob[:4] = np.float32(2.0).tobytes()


def snapshots_swapped(response, blob):
    """get_state's snapshots in the other order: envs restored into each other's states."""
    states = response.get_state.states
    if response.HasField("get_state") and len(states) == 2:
        states[0], states[1] = bytes(states[1]), bytes(states[0])


def fields_dropped(response, blob):
    response.status.field = ""


# Each check, and a server that breaks what it checks.
BROKEN = [
    ("hello_declares_the_protocol_envs_and_caps", hello_of_another_version),
    ("every_reply_carries_its_request_id", shifted_request_ids),
    ("protocol_errors_get_an_error_reply", protocol_errors_as_invalid_arguments),
    ("oversized_requests_are_refused_unread", exhausted_as_ok),
    ("every_env_declares_a_consistent_spec", one_feature_too_many),
    ("batches_have_the_specs_shapes", one_agent_too_many),
    ("same_seeds_give_the_same_bits_on_every_transport", EveryOtherStepNudged()),
    ("refused_steps_change_nothing", refusals_as_ok),
    ("refused_steps_change_nothing", EveryOtherStepNudged()),
    ("refused_resets_change_nothing", refusals_as_ok),
    ("refused_resets_change_nothing", EveryOtherStepNudged()),
    ("bad_reply_slots_are_refused", refusals_as_ok),
    ("bad_reply_slots_are_refused", EveryOtherStepNudged()),
    ("pools_belong_to_their_client_and_close", refusals_as_ok),
    ("finished_episodes_autoreset_on_the_next_step", episodes_dropped),
    ("caps_and_bad_configs_are_refused", fields_dropped),
    ("server_policies_act_within_bounds_and_change_nothing", policy_actions_out_of_bounds),
    ("snapshots_restore_envs_exactly_and_bad_ones_change_nothing", snapshots_swapped),
    ("snapshots_restore_envs_exactly_and_bad_ones_change_nothing", refusals_as_ok),
]


def test_every_check_is_tried_against_a_server_that_breaks_it():
    assert list(dict.fromkeys(name for name, _ in BROKEN)) == list(compliance.CHECKS)


def test_the_real_server_passes_every_check(server):
    outcomes = compliance.run(server.endpoint)
    assert [(o.name, o.detail) for o in outcomes if not o.passed] == []
    assert [o.name for o in outcomes] == list(compliance.CHECKS)


def test_the_proxy_alone_changes_nothing(server):
    proxy = TamperingProxy(server.endpoint, no_change)
    try:
        outcomes = compliance.run(proxy.endpoint)
    finally:
        proxy.close()
    assert [(o.name, o.detail) for o in outcomes if not o.passed] == []


@pytest.mark.parametrize("name,tamper", BROKEN,
                         ids=[f"{name}-{getattr(t, '__name__', type(t).__name__)}"
                              for name, t in BROKEN])
def test_a_check_fails_against_a_server_that_breaks_its_rule(server, name, tamper):
    proxy = TamperingProxy(server.endpoint, tamper)
    try:
        [outcome] = compliance.run(proxy.endpoint, [name], timeout_s=5)
    finally:
        proxy.close()
    assert not outcome.passed and outcome.detail


def test_a_server_that_is_not_atcsim_fails_every_check_without_crashing_the_suite():
    echo = subprocess.Popen([str(BUILD / "atcsim-echo")], stdout=subprocess.PIPE, text=True)
    try:
        endpoint = echo.stdout.readline().split("endpoint=")[1].strip()
        outcomes = compliance.run(endpoint, timeout_s=0.25)  # the echo answers at once
    finally:
        echo.kill()
        echo.wait()
    assert [o.name for o in outcomes if o.passed] == []
    assert all(o.detail for o in outcomes)


def test_the_command_line_exits_0_on_a_pass_and_1_on_a_failure(server):
    command = [sys.executable, "-m", "atcsim.compliance"]
    done = subprocess.run(command + [server.endpoint], capture_output=True, text=True,
                          timeout=120, cwd=REPO)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"{len(compliance.CHECKS)} of {len(compliance.CHECKS)} checks passed" in done.stdout
    proxy = TamperingProxy(server.endpoint, fields_dropped)
    try:
        done = subprocess.run(command + [proxy.endpoint, "--check",
                                         "caps_and_bad_configs_are_refused"],
                              capture_output=True, text=True, timeout=120, cwd=REPO)
    finally:
        proxy.close()
    assert done.returncode == 1
    assert "FAIL  caps_and_bad_configs_are_refused" in done.stdout
    assert "expected RESOURCE_EXHAUSTED about 'make.num_envs'" in done.stdout
    done = subprocess.run(command + [server.endpoint, "--check", "no_such_check"],
                          capture_output=True, text=True, timeout=120, cwd=REPO)
    assert done.returncode == 2 and "no_such_check" in done.stderr

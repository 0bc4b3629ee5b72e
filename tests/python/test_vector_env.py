"""The batched path: shapes, the active mask, autoreset, pipelining and partial batches."""

import numpy as np
import pytest

import atcsim


@pytest.fixture
def venv(server):
    env = atcsim.vector_env({"env": "SA", "num_aircraft": 8}, 6, endpoint=server.endpoint,
                            seed=11)
    yield env
    env.close()


def test_shapes_and_dtypes(venv):
    obs, info = venv.reset(seed=100)
    assert obs.shape == (6, 8, 36) and obs.dtype == np.float32
    assert info["active"].shape == (6, 8) and info["active"].all()
    o, r, term, trunc, info = venv.step(venv.no_action())
    assert r.shape == (6, 8) and r.dtype == np.float32
    assert term.dtype == bool and trunc.dtype == bool
    assert info["autoreset"].shape == (6,)
    assert venv.single_action_space.shape == (2,)
    assert venv.action_space.shape == (6, 8, 2)


def test_active_mask_and_autoreset(venv):
    venv.reset(seed=5)
    seen_inactive = False
    finished = {}
    for _ in range(400):
        obs, r, term, trunc, info = venv.step(venv.no_action())
        inactive = ~info["active"]
        if inactive.any():
            seen_inactive = True
            assert (obs[inactive] == 0).all() and (r[inactive] == 0).all()
            assert not term[inactive].any()
        for e in info["episodes"]:
            if not e["closed_by_autoreset"]:
                finished[e["env_id"]] = e
            else:
                assert info["autoreset"][list(info["env_ids"]).index(e["env_id"])]
        auto = info["autoreset"]
        if auto.any():
            assert info["active"][auto].all()  # a fresh episode: every slot active
            assert (r[auto] == 0).all()
    assert seen_inactive
    assert len(finished) == 6
    assert all(e["terminated"] and e["actions"] == 0 for e in finished.values())


def test_partial_batches_and_pipelining(venv):
    venv.reset(seed=1)
    half = venv.no_action(3)
    h1 = venv.step_async(half, env_ids=[0, 1, 2])
    h2 = venv.step_async(half, env_ids=[3, 4, 5])
    obs_b, *_ , info_b = venv.step_wait(h2)
    obs_a, *_ , info_a = venv.step_wait(h1)
    assert list(info_a["env_ids"]) == [0, 1, 2] and list(info_b["env_ids"]) == [3, 4, 5]
    assert obs_a.shape == (3, 8, 36)


def test_test_set_reset(venv):
    obs1, _ = venv.reset(options={"scenario_set": "test", "scenario_indices": list(range(6))})
    obs2, _ = venv.reset(options={"scenario_set": "test", "scenario_indices": list(range(6))})
    assert np.array_equal(obs1, obs2)
    obs3, _ = venv.reset(options={"scenario_set": "validation",
                                  "scenario_indices": list(range(6))})
    assert not np.array_equal(obs1, obs3)


def test_errors_raise_one_exception_type(venv):
    venv.reset(seed=0)
    bad = venv.no_action()
    bad[0, 0, 1] = np.nan
    with pytest.raises(atcsim.AtcsimError) as err:
        venv.step(bad)
    assert err.value.code == "INVALID_ARGUMENT" and "nan" in err.value.message
    venv.step(venv.no_action())  # still serving, nothing changed


def test_with_state_returns_positions(server):
    env = atcsim.vector_env({"env": "PA", "num_aircraft": 4}, 2, endpoint=server.endpoint,
                            with_state=True)
    _, info = env.reset(seed=3)
    state = info["state"]
    assert state.shape == (2, 4, 4)
    assert ((state[..., 0] >= 20) & (state[..., 0] <= 100)).all()
    assert (state[..., 3] == 1).all()
    env.close()


def test_socket_and_shared_memory_give_the_same_batches(server):
    """A pool whose replies come on the socket and one with its replies in shared memory see
    the same numbers, through subsets; the arrays are read-only views of the frame or slot."""
    from atcsim.connection import Connection
    from atcsim.remote_pool import RemotePool

    config = {"env": "SA", "num_aircraft": 20}
    conn = Connection(server.endpoint, timeout_s=30)
    pools = [RemotePool(conn, config, 16, base_seed=7, shared_memory=shared)
             for shared in (False, True)]
    batches = [pool.reset() for pool in pools]
    rng = np.random.default_rng(1)
    fields = ("obs", "reward", "terminated", "truncated", "active", "present", "autoreset")
    for k in range(30):
        ids = None if k % 2 else [1, 4, 5, 11]
        actions = rng.uniform(-1, 1, (16 if ids is None else 4, 20, 2)).astype(np.float32)
        batches = [pool.step(actions, ids) for pool in pools]
        for name in fields:
            assert np.array_equal(getattr(batches[0], name), getattr(batches[1], name)), name
    for batch in batches:
        assert not batch.obs.flags.writeable and not batch.obs.flags.owndata
    for pool in pools:
        pool.close()
    conn.close()


def test_decode_copies_a_misaligned_frame_and_rejects_a_wrong_size(server):
    """ZeroMQ may hand a frame over at any address: the arrays still come out aligned and
    equal. A blob of the wrong length, or none, is a protocol error, not garbage arrays."""
    from atcsim.connection import Connection
    from atcsim.errors import AtcsimError
    from atcsim.remote_pool import RemotePool

    class ShiftedFrame:  # the same bytes one byte off a 16-byte boundary
        def __init__(self, frame, cut=0):
            self.buffer = memoryview(b"x" + bytes(frame.buffer))[1:len(frame.buffer) + 1 - cut]

        def __len__(self):
            return len(self.buffer)

    conn = Connection(server.endpoint, timeout_s=30)
    pool = RemotePool(conn, {"env": "SA", "num_aircraft": 20}, 16, base_seed=1, with_state=True,
                      shared_memory=False)
    request_id, ids = pool.reset_async(), np.arange(16)
    body, blob = conn.recv_with_blob(request_id)
    want = pool.decode(body, ids, blob)
    got = pool.decode(body, ids, ShiftedFrame(blob))
    for name in ("obs", "reward", "state", "active"):
        assert getattr(got, name).flags.aligned and np.array_equal(getattr(got, name),
                                                                   getattr(want, name)), name
    with pytest.raises(AtcsimError, match="needs a blob of"):
        pool.decode(body, ids, ShiftedFrame(blob, cut=4))
    with pytest.raises(AtcsimError, match="got none"):
        pool.decode(body, ids, None)
    with pytest.raises(AtcsimError, match="a reply of 16 envs to a request for 8"):
        pool.decode(body, ids[:8], blob)
    pool.close()
    conn.close()


def test_a_vector_env_pickles_to_a_fresh_connection(server):
    import pickle
    venv = atcsim.vector_env({"env": "PL5", "num_aircraft": 6}, 3, endpoint=server.endpoint,
                             seed=4)
    first, _ = venv.reset()
    copy = pickle.loads(pickle.dumps(venv))
    assert copy.num_envs == 3 and copy._connection is not venv._connection
    again, _ = copy.reset()
    np.testing.assert_array_equal(first, again)
    venv.step(venv.no_action())
    copy.step(copy.no_action())
    venv.close()
    copy.close()


def test_realism_options_travel_as_params_and_change_the_flight(server):
    """A finite turn rate and a pilot delay, set by name; the spec reports them, and the same
    seed and actions fly differently from the paper's instant turns."""
    def fly(params):
        env = atcsim.vector_env({"env": "PA", "num_aircraft": 4, **params}, 1,
                                endpoint=server.endpoint)
        try:
            env.reset(seed=3)
            env.step(np.ones((1, 4, 1), np.float32))  # every aircraft told +22.5 deg
            obs, *_ = env.step(env.no_action())
            return env.spec.params, obs
        finally:
            env.close()

    paper_params, paper = fly({})
    assert paper_params["sim.turn_rate_deg_s"] == 0 and paper_params["pilot_delay_steps"] == 0
    rate_params, rated = fly({"sim.turn_rate_deg_s": 3.0})
    assert rate_params["sim.turn_rate_deg_s"] == 3.0
    delayed_params, delayed = fly({"pilot_delay_steps": 1})
    assert delayed_params["pilot_delay_steps"] == 1
    assert not np.array_equal(paper, rated) and not np.array_equal(paper, delayed)
    with pytest.raises(atcsim.AtcsimError, match="pilot_delay_steps=-1"):
        fly({"pilot_delay_steps": -1})

"""The soak benchmark's 60-second version (bench/soak.py): 8 clients against one server with
one killed every 2 s, slow readers and clients that vanish without closing. The server stays up,
gives back every pool and open file, and every finished episode replays to the same bits."""

from test_client_bench import load_bench_script

soak = load_bench_script("soak")


def test_a_minute_of_clients_killed_slow_and_vanishing_changes_no_bits():
    r = soak.soak(clients=8, seconds=60, kill_every=2.0, replay=100_000, log=lambda line: None)
    first, last = r["samples"][0], r["samples"][-1]
    assert r["server_alive"]
    assert r["clients_killed"] >= 20 and r["episodes"] >= 20
    assert r["replayed"] == r["episodes"] and r["mismatches"] == 0  # every one replayed
    assert last["pools"] == 0 and last["envs"] == 0  # killed and vanished clients' reclaimed
    assert last["pools_reclaimed"] > 0
    assert last["open_files"] <= first["open_files"] + 2  # their connections closed

#!/usr/bin/env python3
"""Mutation testing of the C++ core, env and pool: plants each mutant below, one at a time, into
a copy of the tree, builds it and runs the fast tests (the Catch2 tests of core/, env/ and pool/)
and then the reference digest. A mutant is killed when a test fails, crashes or runs past 20 s
(the slowest takes under a second); one the tests miss but the digest catches still counts as
surviving the tests.

Usage: scripts/mutate_cpp.py [--work DIR] [--only SUBSTRING] [--min-kill 0.9]
Not part of scripts/test.sh (each mutant is a rebuild); docs/benchmarks.md has the figures.
"""

import argparse
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
FAST_TESTS = r"^(core_|env_|pool_)"
TARGETS = [
    "core_det_math_test", "core_rng_test", "core_scenario_test", "core_simulator_test",
    "core_status_test", "env_priority_filter_test", "env_env_config_test",
    "env_observation_test", "env_reward_test", "env_env_test", "env_mvp_test",
    "env_floor_test", "env_geometric_test",
    "pool_thread_pool_test", "pool_pool_test", "atcsim-digest",
]

SIM, SCEN = "server/core/simulator.cc", "server/core/scenario.cc"
ENV, FILTER, REWARD = "server/env/env.cc", "server/env/priority_filter.cc", "server/env/reward.cc"
OBS, POOL = "server/env/observation.cc", "server/pool/pool.cc"
THREADS, MVP = "server/pool/thread_pool.cc", "server/env/mvp.cc"

# (file, [(exact text, replacement), ...], what the mutant does[, why it is equivalent]). Each
# text must occur once. An equivalent mutant changes no behaviour a test could see; it stays in
# the list with the reason, and out of the kill rate.
MUTANTS = [
    # The simulator.
    (SIM, [("  const double r2 = config_.exit_radius_nm * config_.exit_radius_nm;\n",
            "  CountIntrusions();\n  const double r2 = config_.exit_radius_nm * "
            "config_.exit_radius_nm;\n"),
           ("  present_list_.resize(kept);\n  CountIntrusions();\n",
            "  present_list_.resize(kept);\n")],
     "intrusions counted before the exiting aircraft are removed"),
    (SIM, [("return dx * dx + dy * dy < s2;", "return dx * dx + dy * dy <= s2;")],
     "exactly the separation minimum counts as an intrusion"),
    (SIM, [("for (int b = a + 1; b < p; ++b) row += intrudes(b);",
            "for (int b = a; b < p; ++b) row += intrudes(b);")],
     "an aircraft intrudes on itself"),
    (SIM, [("    in_intrusion_[present_list_[a]] = 1;\n", "")],
     "the first aircraft of an intruding pair is not flagged"),
    (SIM, [("flown_ += speed_kt_ * hours * moving_;", "flown_ += speed_kt_ * hours;")],
     "exited aircraft keep adding flown distance"),
    (SIM, [("  if (h < 0) h += 360.0;\n", "")], "a left turn past north leaves a negative heading"),
    (SIM, [("  ++actions_[i];\n", "")], "turns are not counted per aircraft"),
    (SIM, [("    if (present(i)) flown += std::max(0.0, DistanceToExit(i) - "
            "config_.exit_radius_nm);\n", "")],
     "the overhead ignores the distance still to fly"),
    (SIM, [("minimum += std::max(0.0, straight_[i] - config_.exit_radius_nm);",
            "minimum += straight_[i];")], "the minimum distance ignores the exit radius"),
    (SIM, [("  vx_[i] = speed_kt_[i] * heading_sin_[i];\n  vy_[i] = speed_kt_[i] * heading_cos_[i];"
            "\n  ++actions_[i];",
            "  vx_[i] = speed_kt_[i] * heading_cos_[i];\n  vy_[i] = speed_kt_[i] * heading_sin_[i];"
            "\n  ++actions_[i];")], "a turn swaps the velocity's components"),
    (SIM, [("  ++substeps_;\n", "")], "the sub-step clock does not advance"),
    (SIM, [("    if (dx * dx + dy * dy <= r2) {", "    if (dx * dx + dy * dy <= 0.25 * r2) {")],
     "aircraft exit at half the exit radius"),
    # The scenario generator.
    (SCEN, [("a.speed_kt = rng.Uniform(c.speed_min_kt, c.speed_max_kt);",
             "a.speed_kt = c.speed_min_kt;")], "every speed is the minimum"),
    (SCEN, [("if (dx * dx + dy * dy < sep2) {", "if (dx * dx + dy * dy < sep2 / 4) {")],
     "start separation halved"),
    (SCEN, [("const double t = u * 4.0 * side;", "const double t = u * 3.0 * side;")],
     "no exits on the west edge"),
    (SCEN, [("if (c.num_aircraft < 2) {", "if (c.num_aircraft < 1) {")],
     "one aircraft accepted"),
    (SCEN, [("2 * c.start_margin_nm >= c.sector_size_nm",
             "2 * c.start_margin_nm > c.sector_size_nm")],
     "a margin of half the sector accepted"),
    (SCEN, [("hi = c.sector_size_nm - c.start_margin_nm;", "hi = c.sector_size_nm;")],
     "starts ignore the far margin"),
    (SCEN, [("      *x = side;\n      *y = along;", "      *x = side;\n      *y = side;")],
     "every east exit at the north-east corner"),
    # The env.
    (ENV, [("metrics_.episode_return += reward;", "metrics_.episode_return = reward;")],
     "the episode return is the last reward"),
    (ENV, [("magnitude < config_.min_turn_deg) return;",
            "magnitude <= config_.min_turn_deg) return;")],
     "a turn of exactly the minimum is dropped"),
    (ENV, [("events->turn_size_sum += magnitude / config_.max_turn_deg;",
            "events->turn_size_sum += magnitude;")], "turn size not normalised"),
    (ENV, [("was_present_[i] & (actions[2 * i] > 0.0f);",
            "was_present_[i] & (actions[2 * i] >= 0.0f);")],
     "priority 0 counted as positive"),
    (ENV, [("PriorityFilterInto(actions, 2, was_present_.data()",
            "PriorityFilterInto(actions, 1, was_present_.data()")],
     "the filter reads priorities with stride 1"),
    (ENV, [("ExecuteTurn(chosen_[c], actions[2 * chosen_[c] + 1], &events);",
            "ExecuteTurn(chosen_[c], actions[2 * chosen_[c]], &events);")],
     "the chosen aircraft turns by its priority"),
    (ENV, [("      if (was_present_[i]) ExecuteTurn(i, actions[i], &events);",
            "      ExecuteTurn(i, actions[i], &events);")], "exited aircraft still turn"),
    (ENV, [("total_substeps - sim_.substeps());", "total_substeps - sim_.substeps() + 1);")],
     "the last step runs past the time limit"),
    (ENV, [("s < substeps && sim_.num_present() > 0;", "s < substeps;")],
     "the clock keeps running after everyone left"),
    (ENV, [("const bool episode_truncated = !all_exited && time_up;",
            "const bool episode_truncated = time_up;")], "truncated as well as terminated"),
    (ENV, [("truncated_out[i] = active && present_now && episode_truncated;",
            "truncated_out[i] = active && episode_truncated;")],
     "an aircraft that exits at the time limit is truncated"),
    (ENV, [("terminated_out[i] = active && (individual ? exited_now : episode_terminated);",
            "terminated_out[i] = active && (individual ? exited_now : exited_now);")],
     "global termination ignored"),
    (ENV, [("        !active ? 0.0f\n", "        false ? 0.0f\n")],
     "inactive agents get the reward"),
    (ENV, [("  for (int slot : last_executed_) ++metrics_.actions_per_aircraft[slot];\n", "")],
     "actions per aircraft never counted"),
    (ENV, [("metrics_.aircraft_exited = m - sim_.num_present();",
            "metrics_.aircraft_exited = sim_.num_present();")], "exited counts the present"),
    (ENV, [("std::fill(out.active, out.active + spec_->num_agents, 1);",
            "std::fill(out.active, out.active + spec_->num_agents, 0);")],
     "nobody is active after a reset"),
    (ENV, [("  metrics_.steps += 1;\n", "")], "steps not counted"),
    # The priority filter.
    (FILTER, [("    const float p = priorities[static_cast<long>(i) * stride];\n"
               "    if (!(p >= 0.0f))",
               "    const float p = priorities[i];\n    if (!(p >= 0.0f))"),
              ("p > priorities[static_cast<long>(out[pos - 1]) * stride]",
               "p > priorities[out[pos - 1]]")], "the stride dropped for k > 1"),
    (FILTER, [("(p >= 0.0f) & ((best < 0)", "(p > 0.0f) & ((best < 0)")],
     "k = 1 refuses priority 0"),
    (FILTER, [("((best < 0) | (p > best_p))", "((best < 0) | (p >= best_p))")],
     "k = 1 gives a tie to the higher slot"),
    (FILTER, [("while (pos > 0 && p > priorities", "while (pos > 0 && p >= priorities")],
     "k > 1 gives a tie to the higher slot"),
    (FILTER, [("    if (eligible != nullptr && !eligible[i]) continue;\n", "")],
     "k > 1 chooses exited aircraft"),
    (FILTER, [("  if (k == 1) {", "  if (k <= 2) {")], "k = 2 takes the k = 1 path"),
    # The reward.
    (REWARD, [("t.drift = c.drift * drift_sum / 180.0;", "t.drift = c.drift * drift_sum / 90.0;")],
     "drift normalised by 90 degrees"),
    (REWARD, [("(sim.in_intrusion(i) ? 1.0 : 0.0)", "(sim.in_intrusion(i) ? 0.0 : 1.0)")],
     "RE rewards the aircraft not in intrusion"),
    (REWARD, [("t.priority = c.priority * e.positive_priorities;",
               "t.priority = c.priority * e.executed_turns;")], "priority cost per executed turn"),
    (REWARD, [("c.re_drift * (c.re_drift_offset - drift * detmath::kDegToRad);\n      }\n    }",
               "c.re_drift * (c.re_drift_offset + drift * detmath::kDegToRad);\n      }\n    }")],
     "RE drift term's sign (the shared reward)"),
    (REWARD, [("c.re_drift * (c.re_drift_offset - drift * detmath::kDegToRad);\n    }\n  }",
               "c.re_drift * (c.re_drift_offset + drift * detmath::kDegToRad);\n    }\n  }")],
     "RE drift term's sign (each agent's own reward)"),
    (REWARD, [("t.action_cost = c.action_cost * e.executed_turns;", "t.action_cost = 0;")],
     "no action cost"),
    # The observation.
    (OBS, [("t_h = std::min(std::max(t_h, 0.0), cap_h);",
            "t_h = std::min(std::max(t_h, 0.0), 2 * cap_h);")],
     "time to CPA capped at twice the cap"),
    (OBS, [("block[5] = static_cast<float>(std::sqrt(key[r]));",
            "block[5] = static_cast<float>(key[r]);")], "squared distance reported"),
    (OBS, [("block[1] = static_cast<float>(rx[r] * hc[r] - ry[r] * hs[r]);",
            "block[1] = static_cast<float>(rx[r] * hc[r] + ry[r] * hs[r]);")],
     "the neighbour's frame rotated the wrong way"),
    (OBS, [("const int want = std::min(n, p - (self_index >= 0 ? 1 : 0));",
            "const int want = std::min(n, p);")], "the observer counted as its own neighbour"),
    (OBS, [("if (hinted && within == n + self_within) {",
            "if (hinted && within >= n + self_within) {")],
     "a stale hint kept when others came closer"),
    (OBS, [("    const double key = keys[k];\n", "    const double key = keys[k] * (k + 1);\n")],
     "the nearest-neighbour scan weighs by index"),
    (OBS, [("    nb[1] = static_cast<float>(std::sqrt(s_->best_key[n]));",
            "    nb[1] = static_cast<float>(std::sqrt(dx * dx + dy * dy));")],
     "RE's look-ahead distance is the current one"),
    (OBS, [("    c[i] = at_exit ? 1.0 : raw_c;", "    c[i] = at_exit ? 0.0 : raw_c;")],
     "drift at the exit reads cos 0",
     "equivalent: only an aircraft on its exit point reads it, and one within the exit radius "
     "is removed (and none may start there) before any observation"),
    # The MVP resolver.
    (MVP, [("*dvx -= push_nm * cx / (t * dcpa);", "*dvx += push_nm * cx / (t * dcpa);"),
           ("*dvy -= push_nm * cy / (t * dcpa);", "*dvy += push_nm * cy / (t * dcpa);")],
     "MVP steers toward the intruder"),
    (MVP, [("if (!inside && !(tcpa > 0 && tcpa < lookahead_h && dcpa < zone_nm)) continue;",
            "if (!inside && !(tcpa > 0 && tcpa < 10 * lookahead_h && dcpa < zone_nm)) continue;")],
     "MVP looks ten times as far ahead"),
    (MVP, [("step_h, nullptr, nullptr,\n                     nullptr)) {",
            "step_h, nullptr, nullptr,\n                     nullptr) || true) {")],
     "MVP turns back to the exit without checking the course"),
    (MVP, [("      priority = 0.5 + 0.5 * (1 - earliest_h / lookahead_h);",
            "      priority = 0.2;")], "MVP's resolutions lose the filter to turns back"),
    # The pool.
    (POOL, [("        closed[b] = env.metrics();\n"
             "        env.ResetToScenario(scenarios_[b], view);",
             "        env.ResetToScenario(scenarios_[b], view);\n"
             "        closed[b] = env.metrics();")],
     "the closed episode's metrics taken after the autoreset"),
    (POOL, [("  for (size_t r : resetting) TakeNextSeed(ids[r]);\n", "")],
     "an autoreset repeats the seed"),
    (POOL, [("        finished[b] = env.episode_over();\n", "")],
     "an episode's end is not reported"),
    (POOL, [("episodes->push_back({ids[b], false, envs_[ids[b]]->metrics()});",
             "episodes->push_back({ids[b], true, envs_[ids[b]]->metrics()});")],
     "an ending episode marked as closed by autoreset"),
    (POOL, [("  for (size_t b = 0; b < n; ++b) next_seeds_[ids[b]] = NextInSequence(seeds[b]);\n",
             "")], "a reset leaves the seed sequence where it was"),
    (POOL, [("      seeds[b] = next_seeds_[ids[b]];", "      seeds[b] = next_seeds_[b];")],
     "a partial reset takes the seed of the env at its batch position"),
    (POOL, [("    s[0] = sim.x(i);\n    s[1] = sim.y(i);",
             "    s[0] = sim.y(i);\n    s[1] = sim.x(i);")],
     "the state's x and y swapped"),
    (POOL, [("        out.autoreset[b] = 1;\n", "")], "autoreset not flagged"),
    (POOL, [("        out.autoreset[b] = 0;\n", "")],
     "a stepped env's autoreset flag left unwritten (a fresh reply blob holds garbage)"),
    (POOL, [("    if (seen[id]) {", "    if (false) {")], "duplicate ids accepted"),
    (POOL, [("if (!rs.seeds.empty() && rs.seeds.size() != n) {",
             "if (!rs.seeds.empty() && rs.seeds.size() < n) {")], "too many seeds accepted"),
    (POOL, [("  for (int i = 0; i < a; ++i) present[i] = sim.present(i) ? 1 : 0;",
             "  for (int i = 0; i < a; ++i) present[i] = 1;")], "present always set"),
    # The worker pool.
    (THREADS, [("shares_[t].end = static_cast<int>(static_cast<long>(n) * (t + 1) / threads);",
                "shares_[t].end = static_cast<int>(static_cast<long>(n) * (t + 1) / threads) - "
                "(t == threads - 1 ? 1 : 0);")], "the last index of a batch is skipped"),
]


def run(cmd, cwd, timeout=900):
    """The finished process; one past the timeout reads as a failure with that output."""
    try:
        return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return subprocess.CompletedProcess(cmd, 124, f"timed out after {timeout} s", "")


def prepare(work: pathlib.Path) -> pathlib.Path:
    """Copies the tracked tree into work/src and builds it there once."""
    src = work / "src"
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    for name in files:
        target = src / name
        target.parent.mkdir(parents=True, exist_ok=True)
        # Only files that differ are written, with a fresh time stamp, so a kept build rebuilds
        # what changed, a mutant left behind by an interrupted run included.
        if (ROOT / name).is_file() and (not target.exists() or
                                        target.read_bytes() != (ROOT / name).read_bytes()):
            shutil.copyfile(ROOT / name, target)
    build = work / "build"
    subprocess.run(["cmake", "-S", str(src), "-B", str(build), "-G", "Ninja",
                    "-DCMAKE_BUILD_TYPE=Release", "-DATCSIM_BUILD_BENCH=OFF"],
                   check=True, capture_output=True)
    subprocess.run(["cmake", "--build", str(build), "-j", str(os.cpu_count()), "--target",
                    *TARGETS], check=True, capture_output=True)
    tests = run(["ctest", "--test-dir", str(build), "--no-tests=error", "--timeout", "20", "-R",
                 FAST_TESTS], src)
    if tests.returncode != 0:
        sys.exit("the unmutated tree fails its fast tests:\n" + tests.stdout[-3000:])
    return src


def try_mutant(src: pathlib.Path, build: pathlib.Path, path, edits):
    """Plants one mutant; returns (outcome, tests, digest) with outcome 'killed'/'survived'."""
    file = src / path
    original = file.read_text()
    mutated = original
    for old, new in edits:
        if original.count(old) != 1:
            sys.exit(f"{path}: the mutant's text occurs {original.count(old)} times: {old!r}")
        mutated = mutated.replace(old, new)
    file.write_text(mutated)
    try:
        built = run(["cmake", "--build", str(build), "-j", str(os.cpu_count()), "--target",
                     *TARGETS], src)
        if built.returncode != 0:
            return "stillborn", "does not build", ""
        tests = run(["ctest", "--test-dir", str(build), "--no-tests=error", "-j",
                     str(os.cpu_count()), "--timeout", "20", "-R", FAST_TESTS], src)
        failed = [line.split(" - ", 1)[1].split(" (")[0] for line in tests.stdout.splitlines()
                  if " - " in line and line.strip()[:1].isdigit()]
        digest = run([str(build / "atcsim-digest"), "--check",
                      str(src / "tests/reference_digest.txt")], src, timeout=60)
        digest_word = "digest differs" if digest.returncode != 0 else "digest same"
        if tests.returncode != 0:
            return "killed", f"{len(failed)} failed, first: {failed[0] if failed else '?'}", \
                digest_word
        return "survived", "all passed", digest_word
    finally:
        file.write_text(original)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--work",
                        help="folder for the copy and its build (default: a temporary one)")
    parser.add_argument("--only", default="", help="run the mutants whose text contains this")
    parser.add_argument("--min-kill", type=float, default=0.9,
                        help="exit 1 if the tests kill fewer than this share (default 0.9)")
    args = parser.parse_args()
    # A terminated run still puts the mutated file back (try_mutant's finally).
    signal.signal(signal.SIGTERM, lambda *_: sys.exit("terminated"))
    work = pathlib.Path(args.work or tempfile.mkdtemp(prefix="atcsim-mutants-"))
    work.mkdir(parents=True, exist_ok=True)
    src = prepare(work)
    chosen = [m for m in MUTANTS if args.only in f"{m[0]} {m[2]}"]
    counts = {"killed": 0, "survived": 0, "stillborn": 0, "equivalent": 0}
    caught_by_digest = 0
    start = time.monotonic()
    for n, (path, edits, what, *equivalent) in enumerate(chosen, 1):
        outcome, tests, digest = try_mutant(src, work / "build", path, edits)
        if outcome == "survived" and equivalent:
            outcome, tests = "equivalent", equivalent[0]
        counts[outcome] += 1
        caught_by_digest += outcome == "survived" and digest == "digest differs"
        print(f"{n:3d} {outcome:10s} {path.split('/')[-1]:18s} {what} [{tests}; {digest}]",
              flush=True)
    live = counts["killed"] + counts["survived"]
    rate = counts["killed"] / live if live else 0.0
    print(f"\n{counts['killed']} of {live} mutants killed by the fast C++ tests ({rate:.0%}); "
          f"{caught_by_digest} of the {counts['survived']} survivors caught by the reference "
          f"digest; {counts['equivalent']} equivalent, {counts['stillborn']} did not build; "
          f"{time.monotonic() - start:.0f} s")
    return 0 if rate >= args.min_kill else 1


if __name__ == "__main__":
    sys.exit(main())

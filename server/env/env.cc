#include "server/env/env.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>
#include <utility>

#include "server/env/priority_filter.h"

namespace atcsim {

Env::Env(const EnvConfig& config, std::shared_ptr<const EnvSpec> spec)
    : config_(config),
      spec_(std::move(spec)),
      sim_(config.sim),
      observer_(config),
      was_present_(config.scenario.num_aircraft, 0),
      chosen_(std::max(1, config.priority_k)),
      agent_events_(config.reward.individual != 0.0 ? config.scenario.num_aircraft : 0) {}

Status Env::Create(const EnvConfig& config, std::unique_ptr<Env>* out) {
  ATCSIM_RETURN_IF_ERROR(ValidateEnvConfig(config));
  out->reset(new Env(config, std::make_shared<const EnvSpec>(MakeEnvSpec(config))));
  return Status::Ok();
}

Status Env::CreateMany(const EnvConfig& config, int count, std::vector<std::unique_ptr<Env>>* out) {
  ATCSIM_RETURN_IF_ERROR(ValidateEnvConfig(config));
  const auto spec = std::make_shared<const EnvSpec>(MakeEnvSpec(config));
  std::vector<std::unique_ptr<Env>> envs(std::max(0, count));
  for (std::unique_ptr<Env>& env : envs) env.reset(new Env(config, spec));
  *out = std::move(envs);
  return Status::Ok();
}

Status Env::Reset(uint64_t seed, const StepBuffers& out) {
  Scenario scenario;
  ATCSIM_RETURN_IF_ERROR(GenerateScenario(config_.scenario, seed, &scenario));
  return ResetToScenario(scenario, out);
}

Status Env::ResetToScenario(const Scenario& scenario, const StepBuffers& out) {
  if (static_cast<int>(scenario.aircraft.size()) != spec_->num_agents) {
    return InvalidField("scenario.aircraft.size", scenario.aircraft.size(),
                        "must equal the env's num_aircraft " + std::to_string(spec_->num_agents));
  }
  ATCSIM_RETURN_IF_ERROR(sim_.Reset(scenario));
  scenario_ = scenario;
  started_ = true;
  episode_over_ = false;
  metrics_ = EpisodeMetrics{};
  metrics_.seed = scenario.seed;
  metrics_.num_aircraft = spec_->num_agents;
  metrics_.actions_per_aircraft.assign(spec_->num_agents, 0);
  last_executed_.clear();
  pending_turns_.clear();
  last_terms_ = RewardTerms{};
  std::fill(was_present_.begin(), was_present_.end(), 1);
  observer_.ForgetNeighbours();
  drift_.Update(sim_);
  observer_.Build(sim_, drift_, was_present_.data(), out.obs);
  std::fill(out.reward, out.reward + spec_->num_agents, 0.0f);
  std::fill(out.terminated, out.terminated + spec_->num_agents, 0);
  std::fill(out.truncated, out.truncated + spec_->num_agents, 0);
  std::fill(out.active, out.active + spec_->num_agents, 1);
  return Status::Ok();
}

Status Env::ValidateActions(const float* actions, int batch_row) const {
  const int n = spec_->num_agents * spec_->action_dim;
  for (int k = 0; k < n; ++k) {
    const float v = actions[k];
    if (!std::isfinite(v) || v < spec_->action_low || v > spec_->action_high) {
      const int agent = k / spec_->action_dim;
      const std::string row = batch_row >= 0 ? "[" + std::to_string(batch_row) + "]" : "";
      std::ostringstream bounds;
      bounds << "must be finite and within [" << spec_->action_low << ", " << spec_->action_high
             << "]";
      return InvalidField("actions" + row + "[" + std::to_string(agent) + "]." +
                              spec_->action_names[k % spec_->action_dim],
                          v, bounds.str());
    }
  }
  return Status::Ok();
}

void Env::ExecuteTurn(int slot, float action, StepEvents* events) {
  const double degrees = static_cast<double>(action) * config_.max_turn_deg;
  const double magnitude = std::fabs(degrees);
  if (!(magnitude > 0.0) || magnitude < config_.min_turn_deg) return;
  // The instruction counts now (actions, reward); the aircraft turns once the pilot starts it.
  if (config_.pilot_delay_steps > 0) {
    pending_turns_.push_back({metrics_.steps + config_.pilot_delay_steps, slot, degrees});
  } else {
    sim_.Turn(slot, degrees);
  }
  ++events->executed_turns;
  events->turn_size_sum += magnitude / config_.max_turn_deg;
  last_executed_.push_back(slot);
  if (!agent_events_.empty()) {
    agent_events_[slot].executed_turn = true;
    agent_events_[slot].turn_size = magnitude / config_.max_turn_deg;
  }
}

void Env::StartDueTurns() {
  size_t due = 0;
  while (due < pending_turns_.size() && pending_turns_[due].start_step <= metrics_.steps) {
    const PendingTurn& turn = pending_turns_[due++];
    if (sim_.present(turn.slot)) sim_.Turn(turn.slot, turn.degrees);
  }
  pending_turns_.erase(pending_turns_.begin(), pending_turns_.begin() + due);
}

Status Env::Step(const float* actions, const StepBuffers& out) {
  // The episode's state first: stepping a finished episode is the error, whatever the action.
  if (started_ && !episode_over_) ATCSIM_RETURN_IF_ERROR(ValidateActions(actions));
  return StepValidated(actions, out);
}

Status Env::StepValidated(const float* actions, const StepBuffers& out) {
  if (!started_) return Status(StatusCode::kFailedPrecondition, "step before reset");
  if (episode_over_) {
    return Status(StatusCode::kFailedPrecondition, "the episode has ended; reset first");
  }
  const int m = spec_->num_agents;
  for (int i = 0; i < m; ++i) was_present_[i] = sim_.present(i) ? 1 : 0;

  StepEvents events;
  last_executed_.clear();
  if (!pending_turns_.empty()) StartDueTurns();
  const bool own_rewards = !agent_events_.empty();
  if (own_rewards) std::fill(agent_events_.begin(), agent_events_.end(), AgentEvents{});
  if (config_.use_priority) {
    for (int i = 0; i < m; ++i) {
      events.positive_priorities += was_present_[i] & (actions[2 * i] > 0.0f);  // no branch
    }
    if (own_rewards) {
      for (int i = 0; i < m; ++i) {
        agent_events_[i].positive_priority = was_present_[i] && actions[2 * i] > 0.0f;
      }
    }
    const int chosen =
        PriorityFilterInto(actions, 2, was_present_.data(), m, config_.priority_k, chosen_.data());
    for (int c = 0; c < chosen; ++c) ExecuteTurn(chosen_[c], actions[2 * chosen_[c] + 1], &events);
  } else {
    for (int i = 0; i < m; ++i) {
      if (was_present_[i]) ExecuteTurn(i, actions[i], &events);
    }
  }

  const int64_t total_substeps = std::lround(config_.max_time_s / config_.sim.substep_s);
  const int64_t substeps =
      std::min<int64_t>(config_.substeps_per_step(), total_substeps - sim_.substeps());
  // Stop early once every aircraft has left, so PL20's clock matches four 5 s steps.
  for (int64_t s = 0; s < substeps && sim_.num_present() > 0; ++s) {
    events.intrusions += sim_.Advance();
    if (own_rewards) {
      for (int i : sim_.present_list()) agent_events_[i].intrusion_substeps += sim_.in_intrusion(i);
    }
  }

  drift_.Update(sim_);
  last_terms_ = ComputeReward(config_.reward, sim_, drift_, events);
  const float reward = static_cast<float>(last_terms_.total());
  const bool all_exited = sim_.num_present() == 0;
  const bool time_up = sim_.substeps() >= total_substeps;
  const bool episode_terminated = all_exited;
  const bool episode_truncated = !all_exited && time_up;

  observer_.Build(sim_, drift_, was_present_.data(), out.obs);
  const bool individual = config_.termination == TerminationMode::kIndividual;
  // Local restrict pointers: byte stores may alias anything, so through `out` every store
  // would reload the other pointers.
  uint8_t* __restrict active_out = out.active;
  uint8_t* __restrict terminated_out = out.terminated;
  uint8_t* __restrict truncated_out = out.truncated;
  float* __restrict reward_out = out.reward;
  const uint8_t* __restrict was_present = was_present_.data();
  for (int i = 0; i < m; ++i) {
    const bool active = was_present[i] != 0;
    const bool present_now = sim_.present(i);
    active_out[i] = active;
    reward_out[i] =
        !active ? 0.0f
        : own_rewards
            ? static_cast<float>(
                  ComputeAgentReward(config_.reward, sim_, drift_, agent_events_[i], i).total())
            : reward;
    const bool exited_now = active && !present_now;
    terminated_out[i] = active && (individual ? exited_now : episode_terminated);
    truncated_out[i] = active && present_now && episode_truncated;
  }

  metrics_.steps += 1;
  metrics_.intrusions += events.intrusions;
  metrics_.actions += events.executed_turns;
  for (int slot : last_executed_) ++metrics_.actions_per_aircraft[slot];
  metrics_.episode_return += reward;
  metrics_.aircraft_exited = m - sim_.num_present();
  metrics_.terminated = episode_terminated;
  metrics_.truncated = episode_truncated;
  episode_over_ = episode_terminated || episode_truncated;
  // O(M) with a square root per aircraft: computed once, when the episode ends.
  if (episode_over_) metrics_.distance_overhead = sim_.DistanceOverhead();
  return Status::Ok();
}

void Env::SaveState(StateWriter* out) const {
  out->Put<uint8_t>(started_);
  out->Put<uint8_t>(episode_over_);
  out->Put(scenario_.seed);
  out->Put(scenario_.sector_size_nm);
  out->Put<uint64_t>(scenario_.aircraft.size());
  for (const AircraftStart& a : scenario_.aircraft) {
    for (double v : {a.x, a.y, a.exit_x, a.exit_y, a.speed_kt}) out->Put(v);
  }
  sim_.SaveState(out);
  const EpisodeMetrics& m = metrics_;
  out->Put(m.seed);
  out->Put<int32_t>(m.num_aircraft);
  out->Put(m.intrusions);
  out->Put(m.actions);
  out->PutVector(m.actions_per_aircraft);
  out->Put(m.distance_overhead);
  out->Put<int32_t>(m.steps);
  out->Put<int32_t>(m.aircraft_exited);
  out->Put(m.episode_return);
  out->Put<uint8_t>(m.terminated);
  out->Put<uint8_t>(m.truncated);
  std::vector<int32_t> executed(last_executed_.begin(), last_executed_.end());
  out->PutVector(executed);
  const RewardTerms& t = last_terms_;
  for (double v : {t.intrusion, t.drift, t.turn_size, t.priority, t.action_cost, t.badea}) {
    out->Put(v);
  }
  out->Put<uint64_t>(pending_turns_.size());
  for (const PendingTurn& turn : pending_turns_) {
    out->Put(turn.start_step);
    out->Put<int32_t>(turn.slot);
    out->Put(turn.degrees);
  }
}

Status Env::ReadState(StateReader* in, EnvState* state) const {
  const auto bad = [](const std::string& what) {
    return Status(StatusCode::kInvalidArgument, "env state: " + what);
  };
  const auto flag = [&](bool* out) {
    const uint8_t v = in->Get<uint8_t>();
    *out = v == 1;
    return v <= 1;
  };
  const int m = spec_->num_agents;
  if (!flag(&state->started) || !flag(&state->episode_over)) return bad("a flag is not 0 or 1");
  if (!state->started && state->episode_over) return bad("an episode ended before it started");
  // An env never reset holds no aircraft at all.
  const int n = state->started ? m : 0;
  Scenario& scenario = state->scenario;
  scenario.seed = in->Get<uint64_t>();
  scenario.sector_size_nm = in->Get<double>();
  if (in->Get<uint64_t>() != static_cast<uint64_t>(n)) {
    return bad("the scenario is not of the env's " + std::to_string(n) + " aircraft");
  }
  scenario.aircraft.resize(n);
  for (AircraftStart& a : scenario.aircraft) {
    for (double* v : {&a.x, &a.y, &a.exit_x, &a.exit_y, &a.speed_kt}) *v = in->Get<double>();
  }
  if (!in->ok()) return bad("it ends in the scenario");
  if (state->started) {
    Status s = ValidateScenario(scenario, config_.sim.exit_radius_nm);
    if (!s.ok()) return bad("its scenario: " + s.message());
  }
  ATCSIM_RETURN_IF_ERROR(state->sim.LoadState(in, n));
  EpisodeMetrics& metrics = state->metrics;
  metrics.seed = in->Get<uint64_t>();
  metrics.num_aircraft = in->Get<int32_t>();
  metrics.intrusions = in->Get<int64_t>();
  metrics.actions = in->Get<int64_t>();
  const bool counted = in->GetVector(n, &metrics.actions_per_aircraft);
  metrics.distance_overhead = in->Get<double>();
  metrics.steps = in->Get<int32_t>();
  metrics.aircraft_exited = in->Get<int32_t>();
  metrics.episode_return = in->Get<double>();
  if (!counted || !flag(&metrics.terminated) || !flag(&metrics.truncated) || !in->ok()) {
    return bad("its episode metrics are short or a flag is not 0 or 1");
  }
  // Each aircraft is instructed at most once a step, and the actions are their sum.
  int64_t actions = 0;
  bool counts_in_range = true;
  for (int32_t count : metrics.actions_per_aircraft) {
    counts_in_range &= count >= 0 && count <= metrics.steps;
    actions += count;
  }
  if (metrics.num_aircraft != n || metrics.actions_per_aircraft.size() != static_cast<size_t>(n) ||
      metrics.intrusions < 0 || metrics.intrusions > (int64_t{1} << 53) || metrics.steps < 0 ||
      metrics.steps > spec_->max_steps || !counts_in_range || metrics.actions != actions ||
      metrics.aircraft_exited < 0 || metrics.aircraft_exited > n ||
      !std::isfinite(metrics.distance_overhead) || !std::isfinite(metrics.episode_return)) {
    return bad("its episode metrics are out of range");
  }
  std::vector<int32_t> executed;
  if (!in->GetVector(std::max(n, 1) * static_cast<size_t>(std::max(1, config_.priority_k)),
                     &executed)) {
    return bad("its executed slots are short or too many");
  }
  state->last_executed.assign(executed.begin(), executed.end());
  for (int slot : state->last_executed) {
    if (slot < 0 || slot >= n) return bad("an executed slot is out of range");
  }
  RewardTerms& t = state->last_terms;
  for (double* v : {&t.intrusion, &t.drift, &t.turn_size, &t.priority, &t.action_cost, &t.badea}) {
    *v = in->Get<double>();
    if (!std::isfinite(*v)) return bad("a reward term is not finite");
  }
  // At most every aircraft's instruction in each of the steps a turn waits.
  const uint64_t max_pending =
      static_cast<uint64_t>(n) * (static_cast<uint64_t>(config_.pilot_delay_steps) + 1);
  const uint64_t pending = in->Get<uint64_t>();
  if (!in->ok() || pending > max_pending) return bad("its pending turns are short or too many");
  state->pending_turns.clear();
  for (uint64_t k = 0; k < pending; ++k) {
    PendingTurn turn;
    turn.start_step = in->Get<int64_t>();
    turn.slot = in->Get<int32_t>();
    turn.degrees = in->Get<double>();
    if (!in->ok() || turn.slot < 0 || turn.slot >= n || turn.start_step < 0 ||
        !std::isfinite(turn.degrees)) {
      return bad("a pending turn is short or out of range");
    }
    state->pending_turns.push_back(turn);
  }
  if (in->remaining() != 0) return bad(std::to_string(in->remaining()) + " bytes left over");
  return Status::Ok();
}

void Env::PutState(EnvState&& state, const StepBuffers& out) {
  const int grid_min_present = sim_.grid_min_present();
  started_ = state.started;
  episode_over_ = state.episode_over;
  scenario_ = std::move(state.scenario);
  sim_ = std::move(state.sim);
  sim_.set_grid_min_present(grid_min_present);
  metrics_ = std::move(state.metrics);
  last_executed_ = std::move(state.last_executed);
  last_terms_ = state.last_terms;
  pending_turns_ = std::move(state.pending_turns);
  const int m = spec_->num_agents;
  std::fill(out.reward, out.reward + m, 0.0f);
  std::fill(out.terminated, out.terminated + m, 0);
  std::fill(out.truncated, out.truncated + m, 0);
  if (!started_) {
    std::fill(out.obs, out.obs + static_cast<size_t>(m) * spec_->obs_dim, 0.0f);
    std::fill(out.active, out.active + m, 0);
    return;
  }
  for (int i = 0; i < m; ++i) was_present_[i] = sim_.present(i) ? 1 : 0;
  observer_.ForgetNeighbours();
  drift_.Update(sim_);
  observer_.Build(sim_, drift_, was_present_.data(), out.obs);
  for (int i = 0; i < m; ++i) out.active[i] = was_present_[i] && !episode_over_;
}

}  // namespace atcsim

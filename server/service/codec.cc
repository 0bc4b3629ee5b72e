#include "server/service/codec.h"

#include <algorithm>
#include <cstring>

namespace atcsim {
namespace {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "blobs are little-endian; a big-endian host needs byte swapping here");

void MetricsToProto(const FinishedEpisode& e, v2::EpisodeMetrics* out) {
  const EpisodeMetrics& m = e.metrics;
  out->set_env_id(e.env_id);
  out->set_seed(m.seed);
  out->set_num_aircraft(m.num_aircraft);
  out->set_intrusions(m.intrusions);
  out->set_actions(m.actions);
  for (int32_t v : m.actions_per_aircraft) out->add_actions_per_aircraft(v);
  out->set_distance_overhead(m.distance_overhead);
  out->set_steps(m.steps);
  out->set_aircraft_exited(m.aircraft_exited);
  out->set_episode_return(m.episode_return);
  out->set_terminated(m.terminated);
  out->set_truncated(m.truncated);
  out->set_closed_by_autoreset(e.closed_by_autoreset);
}

// The next multiple of kBlobAlignment from `at`.
size_t Aligned(size_t at) { return (at + kBlobAlignment - 1) / kBlobAlignment * kBlobAlignment; }

}  // namespace

Status EnvConfigFromProto(const v2::EnvConfig& in, EnvConfig* out) {
  EnvConfig c;
  ATCSIM_RETURN_IF_ERROR(MakeEnvConfig(in.env(), &c));
  if (in.has_num_aircraft()) c.scenario.num_aircraft = in.num_aircraft();
  if (in.has_num_neighbours()) c.num_neighbours = in.num_neighbours();
  if (in.has_termination()) {
    ATCSIM_RETURN_IF_ERROR(ParseTerminationMode(in.termination(), &c.termination));
  }
  // Map order is unspecified; apply in sorted order so the result never depends on it.
  std::vector<std::pair<std::string, double>> params(in.params().begin(), in.params().end());
  std::sort(params.begin(), params.end());
  for (const auto& [name, value] : params) ATCSIM_RETURN_IF_ERROR(SetConfigParam(name, value, &c));
  ATCSIM_RETURN_IF_ERROR(ValidateEnvConfig(c));
  *out = c;
  return Status::Ok();
}

void EnvSpecToProto(const EnvSpec& spec, const EnvConfig& config, v2::EnvSpec* out) {
  out->set_env(spec.env_name);
  out->set_num_agents(spec.num_agents);
  out->set_obs_dim(spec.obs_dim);
  for (const FeatureSpec& f : spec.obs_features) {
    v2::Feature* p = out->add_obs_features();
    p->set_name(f.name);
    p->set_unit(f.unit);
    p->set_is_flag(f.is_flag);
    p->set_low(f.low);
    p->set_high(f.high);
  }
  out->set_action_dim(spec.action_dim);
  for (const std::string& name : spec.action_names) out->add_action_names(name);
  out->set_action_low(spec.action_low);
  out->set_action_high(spec.action_high);
  out->set_max_steps(spec.max_steps);
  out->set_step_s(spec.step_s);
  out->set_termination(TerminationModeName(config.termination));
  for (const auto& [name, value] : ListConfigParams(config)) {
    (*out->mutable_resolved_params())[name] = value;
  }
}

BlobLayout MakeBlobLayout(const EnvSpec& spec, size_t envs, bool with_state) {
  const size_t slots = envs * spec.num_agents;
  BlobLayout l;
  l.size[BlobLayout::kObs] = slots * spec.obs_dim * sizeof(float);
  l.size[BlobLayout::kReward] = slots * sizeof(float);
  for (int k = BlobLayout::kTerminated; k <= BlobLayout::kPresent; ++k) l.size[k] = slots;
  l.size[BlobLayout::kAutoreset] = envs;
  l.size[BlobLayout::kState] = with_state ? slots * 4 * sizeof(double) : 0;
  size_t end = 0;
  for (int k = 0; k < BlobLayout::kNumArrays; ++k) {
    if (l.size[k] == 0 && k == BlobLayout::kState) {
      l.offset[k] = end;  // no state: nothing placed, no padding after autoreset
      continue;
    }
    l.offset[k] = Aligned(end);
    end = l.offset[k] + l.size[k];
  }
  l.bytes = end;
  return l;
}

BatchView ViewBlob(const BlobLayout& l, char* blob) {
  size_t end = 0;
  for (int k = 0; k < BlobLayout::kNumArrays; ++k) {
    std::memset(blob + end, 0, l.offset[k] - end);
    end = l.offset[k] + l.size[k];
  }
  const auto at = [&l, blob](BlobLayout::Array k) { return blob + l.offset[k]; };
  BatchView v;
  v.obs = reinterpret_cast<float*>(at(BlobLayout::kObs));
  v.reward = reinterpret_cast<float*>(at(BlobLayout::kReward));
  v.terminated = reinterpret_cast<uint8_t*>(at(BlobLayout::kTerminated));
  v.truncated = reinterpret_cast<uint8_t*>(at(BlobLayout::kTruncated));
  v.active = reinterpret_cast<uint8_t*>(at(BlobLayout::kActive));
  v.present = reinterpret_cast<uint8_t*>(at(BlobLayout::kPresent));
  v.autoreset = reinterpret_cast<uint8_t*>(at(BlobLayout::kAutoreset));
  if (l.size[BlobLayout::kState] > 0) v.state = reinterpret_cast<double*>(at(BlobLayout::kState));
  return v;
}

void EpisodesToProto(const std::vector<FinishedEpisode>& episodes, v2::Batch* out) {
  for (const FinishedEpisode& e : episodes) MetricsToProto(e, out->add_episodes());
}

Status DecodeActions(const void* data, size_t bytes, size_t envs, const EnvSpec& spec,
                     std::vector<float>* out) {
  const size_t count = envs * spec.num_agents * spec.action_dim;
  if (bytes != count * sizeof(float)) {
    return InvalidField("actions", std::to_string(bytes) + " bytes",
                        "must be " + std::to_string(envs) + " envs x " +
                            std::to_string(spec.num_agents) + " agents x " +
                            std::to_string(spec.action_dim) +
                            " x 4 bytes (float32) = " + std::to_string(count * sizeof(float)));
  }
  out->resize(count);
  if (count) std::memcpy(out->data(), data, bytes);
  return Status::Ok();
}

void StatusToProto(const Status& status, v2::Status* out) {
  out->set_code(static_cast<v2::StatusCode>(status.code()));
  out->set_message(status.message());
  out->set_field(status.field());
}

}  // namespace atcsim

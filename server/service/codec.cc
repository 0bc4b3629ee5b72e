#include "server/service/codec.h"

#include <cassert>
#include <cstring>
#include <initializer_list>
#include <type_traits>

namespace atcsim {
namespace {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "tensor blobs are little-endian; a big-endian host needs byte swapping here");

// Places tensors in a batch reply according to the pool's layout.
class TensorPlacer {
 public:
  TensorPlacer(TensorLayout layout, std::vector<TensorFrame>* frames)
      : layout_(layout), frames_(frames) {}

  // `data`: a std::vector or FloatArray. `out` null: only the piece is placed (kShared).
  template <typename Array>
  void Fill(v1::DType dtype, std::initializer_list<int64_t> shape, const Array& data,
            v1::Tensor* out) {
    using T = std::remove_cv_t<std::remove_pointer_t<decltype(data.data())>>;
    const size_t bytes = data.size() * sizeof(T);
    if (out == nullptr) {
      assert(layout_ == TensorLayout::kShared);
      Place(data.data(), bytes);
      return;
    }
    out->set_dtype(dtype);
    out->clear_shape();
    for (int64_t d : shape) out->add_shape(d);
    switch (layout_) {
      case TensorLayout::kInline:
        break;
      case TensorLayout::kLargeFrames:
        if (bytes < kTensorFrameMinBytes) break;
        frames_->push_back({data.data(), bytes, static_cast<uint32_t>(frames_->size() + 1), 0});
        out->set_frame(frames_->back().frame);
        return;
      case TensorLayout::kPacked:
      case TensorLayout::kShared:
        Place(data.data(), bytes);
        // A shared-memory blob is in no frame (Tensor.frame 0); the service writes the pieces.
        if (layout_ == TensorLayout::kPacked) out->set_frame(1);
        out->set_offset(frames_->back().offset);
        assert(num_packed_ < kMaxTensors);
        packed_[num_packed_++] = out;
        return;
    }
    // Not set_data(ptr, size), which builds a temporary std::string: an allocation per tensor.
    out->mutable_data()->assign(reinterpret_cast<const char*>(data.data()), bytes);
  }

  // The next piece of a packed blob.
  void Place(const void* data, size_t bytes) {
    packed_end_ = (packed_end_ + kPackedAlignment - 1) / kPackedAlignment * kPackedAlignment;
    frames_->push_back({data, bytes, 1, packed_end_});
    packed_end_ += bytes;
  }

  // A packed blob under kTensorFrameMinBytes goes into Batch.packed instead of frame 1: a frame
  // of its own costs a small reply more than the copy.
  void Finish(v1::Batch* out) {
    if (layout_ != TensorLayout::kPacked || packed_end_ >= kTensorFrameMinBytes) {
      // kShared: the pieces stay in *frames_ for the service to write into the reply slot.
      out->clear_packed();
      return;
    }
    std::string* blob = out->mutable_packed();
    blob->resize(packed_end_);  // keeps the capacity: no allocation per reply
    WriteFramePieces(frames_->data(), frames_->data() + frames_->size(), blob->data());
    frames_->clear();
    for (int k = 0; k < num_packed_; ++k) packed_[k]->set_frame(0);
  }

 private:
  const TensorLayout layout_;
  std::vector<TensorFrame>* const frames_;
  size_t packed_end_ = 0;
  static constexpr int kMaxTensors = 8;  // obs, reward, 4 flags, autoreset, state
  v1::Tensor* packed_[kMaxTensors];      // the tensors placed in the blob
  int num_packed_ = 0;
};

void MetricsToProto(const FinishedEpisode& e, v1::EpisodeMetrics* out) {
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

}  // namespace

Status EnvConfigFromProto(const v1::EnvConfig& in, EnvConfig* out) {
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

void EnvSpecToProto(const EnvSpec& spec, const EnvConfig& config, v1::EnvSpec* out) {
  out->set_env(spec.env_name);
  out->set_num_agents(spec.num_agents);
  out->set_obs_dim(spec.obs_dim);
  for (const FeatureSpec& f : spec.obs_features) {
    v1::Feature* p = out->add_obs_features();
    p->set_name(f.name);
    p->set_unit(f.unit);
    p->set_is_flag(f.is_flag);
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

size_t LastPieceOfFrame(const std::vector<TensorFrame>& pieces, size_t first) {
  size_t last = first;
  while (last + 1 < pieces.size() && pieces[last + 1].frame == pieces[first].frame) ++last;
  return last;
}

size_t MaxPackedBlobBytes(const EnvSpec& spec, size_t envs, bool with_state) {
  const size_t slots = envs * spec.num_agents;
  // obs and reward (float32), four flag arrays (uint8) per slot, autoreset per env, state
  // (4 float64) per slot; each of the eight tensors padded to kPackedAlignment at most.
  return slots * (spec.obs_dim + 1) * sizeof(float) + slots * 4 + envs +
         (with_state ? slots * 4 * sizeof(double) : 0) + 8 * kPackedAlignment;
}

void WriteFramePieces(const TensorFrame* begin, const TensorFrame* end, char* out, size_t written) {
  for (const TensorFrame* piece = begin; piece != end; ++piece) {
    std::memset(out + written, 0, piece->offset - written);
    // A piece already in place (observations the pool wrote into a reply slot) stays.
    if (piece->data != out + piece->offset)
      std::memcpy(out + piece->offset, piece->data, piece->size);
    written = piece->offset + piece->size;
  }
}

void ClearBatchKeepingBuffers(v1::Batch* batch) {
  batch->clear_env_ids();
  batch->mutable_episodes()->Clear();  // keeps the element objects for reuse
  for (v1::Tensor* t : {batch->mutable_obs(), batch->mutable_reward(), batch->mutable_terminated(),
                        batch->mutable_truncated(), batch->mutable_active(),
                        batch->mutable_present(), batch->mutable_autoreset()}) {
    t->Clear();  // keeps the shape's and the data's capacity
  }
  if (batch->has_state()) batch->mutable_state()->Clear();
  batch->clear_shared_slot();
}

namespace {

// BatchToProto, or with `out` null (kShared only) the blob's pieces alone: one placement, so
// the two cannot disagree.
void PlaceBatch(const BatchResult& in, const EnvSpec& spec, v1::Batch* out, TensorLayout layout,
                std::vector<TensorFrame>* frames) {
  const int64_t b = static_cast<int64_t>(in.env_ids.size()), a = spec.num_agents;
  if (out) {
    for (uint32_t id : in.env_ids) out->add_env_ids(id);
  }
  auto tensor = [out](v1::Tensor* (v1::Batch::*field)()) {
    return out ? (out->*field)() : nullptr;
  };
  // The order is the packed layout's contract (MakeRequest.packed_tensors).
  TensorPlacer place(layout, frames);
  place.Fill(v1::FLOAT32, {b, a, spec.obs_dim}, in.obs, tensor(&v1::Batch::mutable_obs));
  place.Fill(v1::FLOAT32, {b, a}, in.reward, tensor(&v1::Batch::mutable_reward));
  place.Fill(v1::UINT8, {b, a}, in.terminated, tensor(&v1::Batch::mutable_terminated));
  place.Fill(v1::UINT8, {b, a}, in.truncated, tensor(&v1::Batch::mutable_truncated));
  place.Fill(v1::UINT8, {b, a}, in.active, tensor(&v1::Batch::mutable_active));
  place.Fill(v1::UINT8, {b, a}, in.present, tensor(&v1::Batch::mutable_present));
  place.Fill(v1::UINT8, {b}, in.autoreset, tensor(&v1::Batch::mutable_autoreset));
  if (!in.state.empty()) {
    place.Fill(v1::FLOAT64, {b, a, 4}, in.state, tensor(&v1::Batch::mutable_state));
  } else if (out) {
    out->clear_state();
  }
  if (!out) return;
  place.Finish(out);
  for (const FinishedEpisode& e : in.episodes) MetricsToProto(e, out->add_episodes());
}

}  // namespace

void BatchToProto(const BatchResult& in, const EnvSpec& spec, v1::Batch* out, TensorLayout layout,
                  std::vector<TensorFrame>* frames) {
  PlaceBatch(in, spec, out, layout, frames);
}

void PackedBlobPieces(const BatchResult& in, const EnvSpec& spec,
                      std::vector<TensorFrame>* pieces) {
  PlaceBatch(in, spec, nullptr, TensorLayout::kShared, pieces);
}

void AppendEpisodes(const std::vector<FinishedEpisode>& episodes, v1::EpisodeMetrics* scratch,
                    std::string* out) {
  for (const FinishedEpisode& e : episodes) {
    scratch->Clear();
    MetricsToProto(e, scratch);
    AppendTag(v1::Batch::kEpisodesFieldNumber, kWireLengthDelimited, out);
    AppendVarint(scratch->ByteSizeLong(), out);
    scratch->AppendToString(out);
  }
}

void AppendTag(int field, int wire_type, std::string* out) {
  AppendVarint(static_cast<uint64_t>(field) << 3 | static_cast<uint64_t>(wire_type), out);
}

void AppendVarint(uint64_t value, std::string* out) {
  while (value >= 0x80) {
    out->push_back(static_cast<char>(value | 0x80));
    value >>= 7;
  }
  out->push_back(static_cast<char>(value));
}

ActionsView ActionsFromProto(const v1::Tensor& tensor) {
  ActionsView view;
  view.dtype = tensor.dtype();
  view.shape = tensor.shape().data();
  view.rank = tensor.shape_size();
  view.data = tensor.data().data();
  view.bytes = tensor.data().size();
  return view;
}

Status DecodeActions(const ActionsView& t, size_t envs, const EnvSpec& spec,
                     std::vector<float>* out) {
  if (t.dtype != v1::FLOAT32) {
    return InvalidField("actions.dtype", v1::DType_Name(static_cast<v1::DType>(t.dtype)),
                        "must be FLOAT32");
  }
  const int64_t want[3] = {static_cast<int64_t>(envs), spec.num_agents, spec.action_dim};
  if (t.rank != 3 || t.shape[0] != want[0] || t.shape[1] != want[1] || t.shape[2] != want[2]) {
    std::string got;  // only for the message: the hot path builds no strings
    for (int i = 0; i < t.rank; ++i) got += (i ? "," : "") + std::to_string(t.shape[i]);
    return InvalidField("actions.shape", "[" + got + "]",
                        "must be [" + std::to_string(want[0]) + "," + std::to_string(want[1]) +
                            "," + std::to_string(want[2]) + "] (envs, agents, action_dim)");
  }
  const size_t count = envs * spec.num_agents * spec.action_dim;
  if (t.bytes != count * sizeof(float)) {
    return InvalidField("actions.data.size", t.bytes,
                        "must be " + std::to_string(count * sizeof(float)) + " bytes");
  }
  out->resize(count);
  if (count) std::memcpy(out->data(), t.data, count * sizeof(float));
  return Status::Ok();
}

void StatusToProto(const Status& status, v1::Status* out) {
  out->set_code(static_cast<v1::StatusCode>(status.code()));
  out->set_message(status.message());
  out->set_field(status.field());
}

}  // namespace atcsim

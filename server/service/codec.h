// Conversions between the wire messages (atcsim.v2) and the env/pool types, and the layout of a
// batch's blob. The only place, with service.cc, that sees Protobuf.
#ifndef ATCSIM_SERVER_SERVICE_CODEC_H_
#define ATCSIM_SERVER_SERVICE_CODEC_H_

#include <cstddef>
#include <string>
#include <vector>

#include "atcsim/v2/atcsim.pb.h"
#include "server/env/env_config.h"
#include "server/pool/pool.h"

namespace atcsim {

// Resolves a wire EnvConfig: registry defaults for the name, then the explicit fields and params.
Status EnvConfigFromProto(const v2::EnvConfig& in, EnvConfig* out);

// Fills a wire spec from a spec and the config it came from.
void EnvSpecToProto(const EnvSpec& spec, const EnvConfig& config, v2::EnvSpec* out);

// Where each array of a batch's blob lies (atcsim.v2.Batch): in the proto's order, each at the
// next multiple of kBlobAlignment bytes.
struct BlobLayout {
  enum Array { kObs, kReward, kTerminated, kTruncated, kActive, kPresent, kAutoreset, kState };
  static constexpr int kNumArrays = kState + 1;
  size_t offset[kNumArrays] = {};  // where each array starts, in bytes
  size_t size[kNumArrays] = {};    // its length in bytes (0: state without with_state)
  size_t bytes = 0;                // the blob's length: where its last array ends
};

// Where each array of a blob starts: the next multiple of this many bytes.
inline constexpr size_t kBlobAlignment = 16;

// The layout of the blob of `envs` envs of `spec`.
BlobLayout MakeBlobLayout(const EnvSpec& spec, size_t envs, bool with_state);

// The pool's view of a blob at `blob` (kBlobAlignment-aligned, layout.bytes long) with the gaps
// between its arrays zeroed, so the pool writes the arrays in place.
BatchView ViewBlob(const BlobLayout& layout, char* blob);

// Fills the wire episodes of a batch.
void EpisodesToProto(const std::vector<FinishedEpisode>& episodes, v2::Batch* out);

// Checks a step's actions frame (`bytes` long) against `envs` envs of `spec` and copies it out
// (float32 [envs, agents, action_dim], C order); the error names the sizes.
Status DecodeActions(const void* data, size_t bytes, size_t envs, const EnvSpec& spec,
                     std::vector<float>* out);

// The wire form of a status.
void StatusToProto(const Status& status, v2::Status* out);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_CODEC_H_

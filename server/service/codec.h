// Conversions between the wire messages (atcsim.v1) and the env/pool types. The only place,
// with service.cc, that sees Protobuf.
#ifndef ATCSIM_SERVER_SERVICE_CODEC_H_
#define ATCSIM_SERVER_SERVICE_CODEC_H_

#include <vector>

#include "atcsim/v1/atcsim.pb.h"
#include "server/env/env_config.h"
#include "server/pool/pool.h"

namespace atcsim {

// Resolves a wire EnvConfig: registry defaults for the name, then the explicit fields and params.
Status EnvConfigFromProto(const v1::EnvConfig& in, EnvConfig* out);

// Fills a wire spec from a spec and the config it came from.
void EnvSpecToProto(const EnvSpec& spec, const EnvConfig& config, v1::EnvSpec* out);

// A tensor's bytes sent as a ZeroMQ frame of their own after the Response frame; they point into
// the pool result, which outlives the reply's send.
struct TensorFrame {
  const void* data;
  size_t size;
};

// Tensors at least this large go out of band when the pool asked for tensor frames.
inline constexpr size_t kTensorFrameMinBytes = 32 << 10;

// Fills a wire batch from a pool result. With `frames` non-null, tensors of at least
// kTensorFrameMinBytes are left out of the message: appended to *frames, their Tensor.frame set
// to their 1-based position there.
void BatchToProto(const BatchResult& in, const EnvSpec& spec, v1::Batch* out,
                  std::vector<TensorFrame>* frames = nullptr);

// Checks an actions tensor (FLOAT32, shape [envs, agents, action_dim], matching byte count) and
// copies it out; the error names what was wrong.
Status DecodeActions(const v1::Tensor& tensor, size_t envs, const EnvSpec& spec,
                     std::vector<float>* out);

// The wire form of a status.
void StatusToProto(const Status& status, v1::Status* out);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_CODEC_H_

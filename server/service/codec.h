// Conversions between the wire messages (atcsim.v1) and the env/pool types. The only place,
// with service.cc, that sees Protobuf.
#ifndef ATCSIM_SERVER_SERVICE_CODEC_H_
#define ATCSIM_SERVER_SERVICE_CODEC_H_

#include <string>
#include <vector>

#include "atcsim/v1/atcsim.pb.h"
#include "server/env/env_config.h"
#include "server/pool/pool.h"
#include "server/service/step_wire.h"

namespace atcsim {

// Resolves a wire EnvConfig: registry defaults for the name, then the explicit fields and params.
Status EnvConfigFromProto(const v1::EnvConfig& in, EnvConfig* out);

// Fills a wire spec from a spec and the config it came from.
void EnvSpecToProto(const EnvSpec& spec, const EnvConfig& config, v1::EnvSpec* out);

// How a pool's batch tensors travel (MakeRequest.tensor_frames / packed_tensors).
enum class TensorLayout {
  kInline,       // every tensor inside the Response message
  kLargeFrames,  // tensors of at least kTensorFrameMinBytes in frames of their own
  kPacked,       // all tensors in one blob, each at a kPackedAlignment multiple: Batch.packed
                 // when under kTensorFrameMinBytes, else one frame
  kShared,       // kPacked's blob, whatever its size, for the caller to write into a reply slot
                 // of shared memory: its pieces go to *frames, and no Tensor names a frame
};

// Bytes that travel out of band: `size` bytes from `data`, `offset` bytes into the `frame`-th
// ZeroMQ frame after the Response frame (1-based). They point into the pool result, which
// outlives the reply's send. A frame ends where its last piece does; gaps between pieces are
// zero bytes.
struct TensorFrame {
  const void* data;
  size_t size;
  uint32_t frame = 1;
  size_t offset = 0;
};

// Tensors (kLargeFrames) and packed blobs (kPacked) at least this large go out of band.
inline constexpr size_t kTensorFrameMinBytes = 32 << 10;
// Where each tensor of a kPacked batch starts: the next multiple of this many bytes.
inline constexpr size_t kPackedAlignment = 16;

// The index of the last of `pieces` that belongs to the same frame as pieces[first] (a frame's
// pieces are adjacent).
size_t LastPieceOfFrame(const std::vector<TensorFrame>& pieces, size_t first);

// An upper bound on the bytes of a kPacked blob of up to `envs` envs of `spec`: every tensor and
// its alignment padding.
size_t MaxPackedBlobBytes(const EnvSpec& spec, size_t envs, bool with_state);

// Writes the pieces [begin, end) of one frame, in offset order, into `out` (as long as the last
// piece's end), the gaps between them zero; the first `written` bytes of `out` are already
// filled (the pieces start at or after them), and a piece whose data is already at its place
// in `out` is left as it is.
void WriteFramePieces(const TensorFrame* begin, const TensorFrame* end, char* out,
                      size_t written = 0);

// Empties a batch for BatchToProto to refill, keeping its tensors and their buffers (Clear()
// would free and later reallocate every one: a fifth of a small step's time).
void ClearBatchKeepingBuffers(v1::Batch* batch);

// Fills a wire batch from a pool result. Tensors that `layout` sends out of band are left out
// of the message (Tensor.frame and Tensor.offset say where they are) and appended to *frames,
// in frame and offset order; `frames` may be null only for kInline. For kShared the caller
// writes the pieces (WriteFramePieces) and sets Batch.shared_slot.
void BatchToProto(const BatchResult& in, const EnvSpec& spec, v1::Batch* out,
                  TensorLayout layout = TensorLayout::kInline,
                  std::vector<TensorFrame>* frames = nullptr);

// A parsed actions tensor as ReadStepRequest gives one; it points into `tensor`.
ActionsView ActionsFromProto(const v1::Tensor& tensor);

// The pieces of the batch's packed blob, as BatchToProto places them for kShared (in frame 1,
// at their offsets), without filling a wire batch.
void PackedBlobPieces(const BatchResult& in, const EnvSpec& spec, std::vector<TensorFrame>* pieces);

// Appends the wire form of Batch.episodes holding `episodes` (each field's tag, length and
// message, as protobuf writes them), using `scratch` for each message.
void AppendEpisodes(const std::vector<FinishedEpisode>& episodes, v1::EpisodeMetrics* scratch,
                    std::string* out);

// Protobuf's wire types of the fields written by hand.
inline constexpr int kWireVarint = 0;
inline constexpr int kWireLengthDelimited = 2;

// Appends a field's tag: its number and wire type.
void AppendTag(int field, int wire_type, std::string* out);

// Appends `value` as a protobuf varint.
void AppendVarint(uint64_t value, std::string* out);

// Checks an actions tensor (FLOAT32, shape [envs, agents, action_dim], matching byte count) and
// copies it out; the error names what was wrong.
Status DecodeActions(const ActionsView& actions, size_t envs, const EnvSpec& spec,
                     std::vector<float>* out);

// The wire form of a status.
void StatusToProto(const Status& status, v1::Status* out);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_CODEC_H_

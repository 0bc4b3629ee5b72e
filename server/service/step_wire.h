// Step requests read straight off the wire, without protobuf. A step is most of what a server
// parses, and protobuf's parser, run with cold caches after the serve loop's wait, took about
// 3 us of a single env's round trip (bench/server_ab.py --round-trip). This reader knows one
// encoding, the one protobuf itself writes; anything else it declines, and the caller parses
// the bytes with protobuf as before.
#ifndef ATCSIM_SERVER_SERVICE_STEP_WIRE_H_
#define ATCSIM_SERVER_SERVICE_STEP_WIRE_H_

#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

namespace atcsim {

// A step's actions tensor as it arrived: its bytes stay in the request's buffer.
struct ActionsView {
  int32_t dtype = 0;  // an atcsim.v1.DType value
  const int64_t* shape = nullptr;
  int rank = 0;  // entries in shape
  const char* data = nullptr;
  size_t bytes = 0;
};

// The fields of an atcsim.v1.Request whose body is a step.
struct StepRequestView {
  // The most actions dimensions the reader takes; the server wants 3.
  static constexpr int kMaxRank = 4;

  StepRequestView() = default;
  // Not copied: actions.shape points into this object.
  StepRequestView(const StepRequestView&) = delete;
  StepRequestView& operator=(const StepRequestView&) = delete;

  uint32_t protocol_version = 0;
  uint64_t request_id = 0;
  std::optional<uint32_t> reply_slot;
  uint64_t pool_id = 0;
  std::vector<uint32_t> env_ids;  // empty: the whole pool
  ActionsView actions;            // its shape points into shape_storage
  int64_t shape_storage[kMaxRank] = {};
};

// Reads `size` bytes as a step request: each field of Request, StepRequest and the actions
// Tensor at most once, with the wire type protobuf writes for it (env_ids and shape packed),
// varints that fit their fields, the actions present, and no other field. Returns false for
// anything else, leaving *out in an unspecified state: an encoding this does not take, another
// request, or bytes protobuf would refuse. Where it returns true, protobuf parses the same
// bytes to the same values (tests/service/step_wire_test.cc).
bool ReadStepRequest(const void* data, size_t size, StepRequestView* out);

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_STEP_WIRE_H_

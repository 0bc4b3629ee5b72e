#include "server/service/step_wire.h"

#include <limits>

namespace atcsim {
namespace {

// Wire types (protobuf's encoding).
constexpr uint32_t kVarint = 0;
constexpr uint32_t kLengthDelimited = 2;

// Field numbers of atcsim.v1 (proto/atcsim/v1/atcsim.proto).
constexpr uint32_t kRequestProtocolVersion = 1;
constexpr uint32_t kRequestRequestId = 2;
constexpr uint32_t kRequestReplySlot = 3;
constexpr uint32_t kRequestStep = 13;
constexpr uint32_t kStepPoolId = 1;
constexpr uint32_t kStepEnvIds = 2;
constexpr uint32_t kStepActions = 3;
constexpr uint32_t kTensorDtype = 1;
constexpr uint32_t kTensorShape = 2;
constexpr uint32_t kTensorData = 3;

// A cursor over one message's bytes.
class Reader {
 public:
  Reader(const uint8_t* begin, const uint8_t* end) : p_(begin), end_(end) {}

  bool done() const { return p_ == end_; }

  // A varint of at most ten bytes. Bits past the 64th are dropped, as protobuf drops them.
  bool Varint(uint64_t* value) {
    uint64_t v = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      if (p_ == end_) return false;
      const uint64_t byte = *p_++;
      v |= (byte & 0x7f) << shift;
      if (byte < 0x80) {
        *value = v;
        return true;
      }
    }
    return false;
  }

  // A varint that fits 32 bits; a larger one, which protobuf would truncate, is declined.
  bool Varint32(uint32_t* value) {
    uint64_t v;
    if (!Varint(&v) || v > std::numeric_limits<uint32_t>::max()) return false;
    *value = static_cast<uint32_t>(v);
    return true;
  }

  // A field's number and wire type (field 0, which protobuf refuses, matches no field here).
  bool Tag(uint32_t* field, uint32_t* wire_type) {
    uint32_t tag;
    if (!Varint32(&tag)) return false;
    *field = tag >> 3;
    *wire_type = tag & 7;
    return true;
  }

  // The payload of a length-delimited field, which must lie within this message.
  bool Bytes(Reader* payload) {
    uint64_t length;
    if (!Varint(&length) || length > static_cast<uint64_t>(end_ - p_)) return false;
    *payload = Reader(p_, p_ + length);
    p_ += length;
    return true;
  }

  const uint8_t* position() const { return p_; }
  size_t remaining() const { return static_cast<size_t>(end_ - p_); }

 private:
  const uint8_t* p_;
  const uint8_t* end_;
};

// Marks field `bit` in *seen; false if it was marked already (a field given twice) or is past
// the fields of a step request, all numbered below 16.
bool FirstTime(uint32_t bit, uint32_t* seen) {
  if (bit > 15 || (*seen & (1u << bit))) return false;
  *seen |= 1u << bit;
  return true;
}

bool ReadTensor(Reader in, ActionsView* out, int64_t* shape_storage) {
  uint32_t seen = 0;
  *out = ActionsView();
  out->shape = shape_storage;
  while (!in.done()) {
    uint32_t field, wire_type;
    if (!in.Tag(&field, &wire_type) || !FirstTime(field, &seen)) return false;
    if (field == kTensorDtype && wire_type == kVarint) {
      uint64_t dtype;
      // An enum is an int32; negative values (ten bytes on the wire) are declined.
      if (!in.Varint(&dtype) || dtype > std::numeric_limits<int32_t>::max()) return false;
      out->dtype = static_cast<int32_t>(dtype);
    } else if (field == kTensorShape && wire_type == kLengthDelimited) {
      Reader packed(nullptr, nullptr);
      if (!in.Bytes(&packed)) return false;
      while (!packed.done()) {
        uint64_t dim;
        if (out->rank == StepRequestView::kMaxRank || !packed.Varint(&dim)) return false;
        shape_storage[out->rank++] = static_cast<int64_t>(dim);  // int64: two's complement
      }
    } else if (field == kTensorData && wire_type == kLengthDelimited) {
      Reader payload(nullptr, nullptr);
      if (!in.Bytes(&payload)) return false;
      out->data = reinterpret_cast<const char*>(payload.position());
      out->bytes = payload.remaining();
    } else {
      return false;
    }
  }
  return true;
}

bool ReadStep(Reader in, StepRequestView* out) {
  uint32_t seen = 0;
  while (!in.done()) {
    uint32_t field, wire_type;
    if (!in.Tag(&field, &wire_type) || !FirstTime(field, &seen)) return false;
    if (field == kStepPoolId && wire_type == kVarint) {
      if (!in.Varint(&out->pool_id)) return false;
    } else if (field == kStepEnvIds && wire_type == kLengthDelimited) {
      Reader packed(nullptr, nullptr);
      if (!in.Bytes(&packed)) return false;
      while (!packed.done()) {
        uint32_t id;
        if (!packed.Varint32(&id)) return false;
        out->env_ids.push_back(id);
      }
    } else if (field == kStepActions && wire_type == kLengthDelimited) {
      Reader tensor(nullptr, nullptr);
      if (!in.Bytes(&tensor) || !ReadTensor(tensor, &out->actions, out->shape_storage)) {
        return false;
      }
    } else {
      return false;
    }
  }
  // Without actions protobuf gives an empty tensor, whose error the protobuf path names.
  return (seen & (1u << kStepActions)) != 0;
}

}  // namespace

bool ReadStepRequest(const void* data, size_t size, StepRequestView* out) {
  const uint8_t* begin = static_cast<const uint8_t*>(data);
  Reader in(begin, begin + size);
  out->protocol_version = 0;
  out->request_id = 0;
  out->reply_slot.reset();
  out->pool_id = 0;
  out->env_ids.clear();
  uint32_t seen = 0;
  while (!in.done()) {
    uint32_t field, wire_type;
    if (!in.Tag(&field, &wire_type) || !FirstTime(field, &seen)) return false;
    if (field == kRequestProtocolVersion && wire_type == kVarint) {
      if (!in.Varint32(&out->protocol_version)) return false;
    } else if (field == kRequestRequestId && wire_type == kVarint) {
      if (!in.Varint(&out->request_id)) return false;
    } else if (field == kRequestReplySlot && wire_type == kVarint) {
      uint32_t slot;
      if (!in.Varint32(&slot)) return false;
      out->reply_slot = slot;
    } else if (field == kRequestStep && wire_type == kLengthDelimited) {
      Reader step(nullptr, nullptr);
      if (!in.Bytes(&step) || !ReadStep(step, out)) return false;
    } else {
      return false;
    }
  }
  return (seen & (1u << kRequestStep)) != 0;
}

}  // namespace atcsim

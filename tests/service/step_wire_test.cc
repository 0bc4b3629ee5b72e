#include "server/service/step_wire.h"

#include <catch2/catch.hpp>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "atcsim/v1/atcsim.pb.h"
#include "tests/service/service_test_util.h"

namespace atcsim {
namespace {

using testing::PutBytesField;
using testing::PutVarintField;

// The values protobuf parsed equal those the reader read.
void RequireSame(const StepRequestView& view, const v1::Request& r) {
  REQUIRE(r.body_case() == v1::Request::kStep);
  CHECK(view.protocol_version == r.protocol_version());
  CHECK(view.request_id == r.request_id());
  CHECK(view.reply_slot.has_value() == r.has_reply_slot());
  CHECK(view.reply_slot.value_or(0) == r.reply_slot());
  const v1::StepRequest& step = r.step();
  CHECK(view.pool_id == step.pool_id());
  CHECK(view.env_ids == std::vector<uint32_t>(step.env_ids().begin(), step.env_ids().end()));
  REQUIRE(step.has_actions());
  const v1::Tensor& t = step.actions();
  CHECK(view.actions.dtype == t.dtype());
  REQUIRE(view.actions.rank == t.shape_size());
  for (int i = 0; i < t.shape_size(); ++i) CHECK(view.actions.shape[i] == t.shape(i));
  CHECK(std::string(view.actions.data, view.actions.bytes) == t.data());
  for (const google::protobuf::Message* m : {static_cast<const google::protobuf::Message*>(&r),
                                             static_cast<const google::protobuf::Message*>(&step),
                                             static_cast<const google::protobuf::Message*>(&t)}) {
    CHECK(m->GetReflection()->GetUnknownFields(*m).empty());
  }
}

// A step request with values drawn from the edges of each field's type as well as small ones.
v1::Request RandomStep(std::mt19937_64* rng) {
  auto pick = [&](std::vector<uint64_t> edges) {
    const uint64_t k = (*rng)() % (edges.size() + 2);
    return k < edges.size() ? edges[k] : (*rng)() % (k == edges.size() ? 300 : UINT64_MAX);
  };
  const uint64_t u32_max = std::numeric_limits<uint32_t>::max();
  v1::Request r;
  r.set_protocol_version(static_cast<uint32_t>(pick({0, 1, 127, 128, u32_max}) & u32_max));
  r.set_request_id(pick({0, 1, 127, 128, UINT64_MAX, uint64_t{1} << 63}));
  if ((*rng)() % 3 == 0) r.set_reply_slot(static_cast<uint32_t>(pick({0, 1, u32_max}) & u32_max));
  v1::StepRequest* step = r.mutable_step();
  step->set_pool_id(pick({0, 1, UINT64_MAX}));
  const int ids = static_cast<int>((*rng)() % 5);
  for (int i = 0; i < ids; ++i)
    step->add_env_ids(static_cast<uint32_t>(pick({0, u32_max}) & u32_max));
  v1::Tensor* t = step->mutable_actions();
  t->set_dtype(static_cast<v1::DType>(pick({0, 1, 2, 3, 4}) % 8));
  const int rank = static_cast<int>((*rng)() % (StepRequestView::kMaxRank + 1));
  for (int i = 0; i < rank; ++i) {
    t->add_shape(static_cast<int64_t>(pick({0, 1, 20, uint64_t(-1), uint64_t{1} << 63})));
  }
  std::string data((*rng)() % 200, '\0');
  for (char& c : data) c = static_cast<char>((*rng)());
  t->set_data(data);
  return r;
}

TEST_CASE("A step protobuf serialises is read with the values protobuf parses") {
  std::mt19937_64 rng(7);
  StepRequestView view;
  for (int k = 0; k < 3000; ++k) {
    const v1::Request r = RandomStep(&rng);
    const std::string bytes = r.SerializeAsString();
    REQUIRE(ReadStepRequest(bytes.data(), bytes.size(), &view));
    RequireSame(view, r);
  }
  SECTION("also with every field at its default, and read again into a used view") {
    v1::Request r;
    r.mutable_step()->mutable_actions();
    const std::string bytes = r.SerializeAsString();
    REQUIRE(ReadStepRequest(bytes.data(), bytes.size(), &view));
    RequireSame(view, r);
  }
}

TEST_CASE("Encodings the reader declines are left to protobuf, which parses them") {
  v1::Request base;
  base.set_protocol_version(1);
  base.set_request_id(9);
  base.mutable_step()->set_pool_id(3);
  v1::Tensor* t = base.mutable_step()->mutable_actions();
  t->set_dtype(v1::FLOAT32);
  for (int d : {1, 20, 2}) t->add_shape(d);
  t->set_data(std::string(160, '\x3f'));
  std::string tensor = t->SerializeAsString();
  std::string head;
  PutVarintField(1, 1, &head);
  PutVarintField(2, 9, &head);
  auto request = [&](const std::string& step_body, const std::string& extra = "") {
    std::string out = head + extra;
    PutBytesField(13, step_body, &out);
    return out;
  };
  std::string pool;
  PutVarintField(1, 3, &pool);
  std::string actions;
  PutBytesField(3, tensor, &actions);
  StepRequestView view;
  // The hand encoder writes what protobuf writes.
  REQUIRE(request(pool + actions) == base.SerializeAsString());
  REQUIRE(ReadStepRequest(request(pool + actions).data(), request(pool + actions).size(), &view));

  std::string unpacked_shape;  // the shape's entries as separate varint fields
  PutVarintField(1, v1::FLOAT32, &unpacked_shape);
  for (int d : {1, 20, 2}) PutVarintField(2, d, &unpacked_shape);
  PutBytesField(3, t->data(), &unpacked_shape);
  std::string unpacked_ids;
  PutVarintField(2, 0, &unpacked_ids);
  std::string frame;
  PutVarintField(4, 1, &frame);
  std::string unknown;
  PutVarintField(7, 1, &unknown);
  std::string hello;
  PutBytesField(10, "", &hello);
  std::string big_version;
  PutVarintField(1, uint64_t{1} << 32 | 1, &big_version);
  std::string negative_dtype;  // a tensor whose dtype is -1
  PutVarintField(1, static_cast<uint64_t>(-1), &negative_dtype);
  PutBytesField(3, t->data(), &negative_dtype);
  std::string five_dims;
  PutBytesField(2, std::string(5, '\x01'), &five_dims);
  std::string big_id;
  PutBytesField(2, "\x80\x80\x80\x80\x10", &big_id);  // 2^32 as a packed uint32

  const std::vector<std::pair<std::string, std::string>> declined = {
      {"the shape unpacked", request(pool +
                                     [&] {
                                       std::string a;
                                       PutBytesField(3, unpacked_shape, &a);
                                       return a;
                                     }())},
      {"an env id unpacked", request(pool + unpacked_ids + actions)},
      {"the pool id twice (protobuf keeps the last)", request(pool + pool + actions)},
      {"the actions twice (protobuf merges them)", request(pool + actions + actions)},
      {"the step twice (protobuf merges them)", request(pool + actions) +
                                                    [&] {
                                                      std::string s;
                                                      PutBytesField(13, pool, &s);
                                                      return s;
                                                    }()},
      {"a Tensor.frame", request(pool +
                                 [&] {
                                   std::string a;
                                   PutBytesField(3, tensor + frame, &a);
                                   return a;
                                 }())},
      {"a field the step does not have", request(pool + unknown + actions)},
      {"a field the request does not have", request(pool + actions, unknown)},
      {"a hello beside the step (protobuf keeps the last of a oneof)",
       request(pool + actions, hello)},
      {"a version past uint32 (protobuf truncates it)", request(pool + actions, big_version)},
      {"a negative dtype", request(pool +
                                   [&] {
                                     std::string a;
                                     PutBytesField(3, negative_dtype, &a);
                                     return a;
                                   }())},
      {"five dimensions", request(pool +
                                  [&] {
                                    std::string a;
                                    std::string body;
                                    PutVarintField(1, v1::FLOAT32, &body);
                                    body += five_dims;
                                    PutBytesField(3, body, &a);
                                    return a;
                                  }())},
      {"an env id past uint32 (protobuf truncates it)", request(pool + big_id + actions)},
      {"no actions", request(pool)},
      {"no step: a hello", head + hello},
  };
  for (const auto& [what, bytes] : declined) {
    INFO(what);
    CHECK_FALSE(ReadStepRequest(bytes.data(), bytes.size(), &view));
    v1::Request parsed;
    CHECK(parsed.ParseFromString(bytes));
  }
}

TEST_CASE("Varints are read as protobuf reads them, up to ten bytes") {
  StepRequestView view;
  std::string actions;
  PutBytesField(3, "", &actions);
  for (const std::string& id : {std::string("\x80\x00", 2),          // 0 in two bytes
                                std::string(9, '\xff') + "\x01",     // 2^64 - 1
                                std::string(9, '\xff') + "\x7f"}) {  // bits past 64: dropped
    std::string bytes = "\x10" + id;
    PutBytesField(13, actions, &bytes);
    INFO("request id bytes " << id.size());
    REQUIRE(ReadStepRequest(bytes.data(), bytes.size(), &view));
    v1::Request parsed;
    REQUIRE(parsed.ParseFromString(bytes));
    RequireSame(view, parsed);
  }
  std::string eleven = "\x10" + std::string(10, '\xff') + "\x01";  // refused by protobuf too
  PutBytesField(13, actions, &eleven);
  CHECK_FALSE(ReadStepRequest(eleven.data(), eleven.size(), &view));
  v1::Request parsed;
  CHECK_FALSE(parsed.ParseFromString(eleven));
}

TEST_CASE("Damaged bytes the reader takes parse with protobuf to the same values") {
  std::mt19937_64 rng(11);
  StepRequestView view;
  int taken = 0, tried = 0;
  for (int k = 0; k < 40; ++k) {
    const std::string bytes = RandomStep(&rng).SerializeAsString();
    std::vector<std::string> damaged;
    for (size_t n = 0; n < bytes.size(); ++n) damaged.push_back(bytes.substr(0, n));
    for (int m = 0; m < 150; ++m) {
      std::string d = bytes;
      const size_t at = rng() % d.size();
      switch (rng() % 4) {
        case 0:
          d[at] = static_cast<char>(rng());
          break;
        case 1:
          d[at] ^= static_cast<char>(1 << (rng() % 8));
          break;
        case 2:
          d.insert(at, 1, static_cast<char>(rng()));
          break;
        default:
          d.erase(at, 1);
      }
      damaged.push_back(d);
    }
    for (const std::string& d : damaged) {
      ++tried;
      if (!ReadStepRequest(d.data(), d.size(), &view)) continue;
      ++taken;
      v1::Request parsed;
      INFO("damaged copy " << tried);
      REQUIRE(parsed.ParseFromString(d));
      RequireSame(view, parsed);
    }
  }
  // Most damage in the actions' bytes leaves a valid request: the check above is not vacuous.
  CHECK(taken > tried / 10);
  CHECK(taken < tried);
}

}  // namespace
}  // namespace atcsim

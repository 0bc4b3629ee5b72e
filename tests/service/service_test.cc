#include "server/service/service.h"

#include <fcntl.h>
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <google/protobuf/stubs/logging.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <catch2/catch.hpp>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <new>
#include <random>
#include <string>
#include <vector>

#include "tests/service/service_test_util.h"

// Counts this thread's heap allocations while g_count_allocations is set (the replaceable global
// operator new; protobuf, the standard containers and strings all allocate through it).
namespace {
thread_local bool g_count_allocations = false;
thread_local long g_allocations = 0;
}  // namespace

// gcc sees operator new's calls inlined into code that frees through these replacements and
// warns of a new/free mismatch, which the replacement as a set makes right.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t size) {
  if (g_count_allocations) ++g_allocations;
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return ::operator new(size); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
// The nothrow forms too: whatever is replaced must be replaced as a set, or memory from a
// library's own nothrow new (AddressSanitizer's, Catch2 registers tests with it) comes back
// through the free above.
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  if (g_count_allocations) ++g_allocations;
  return std::malloc(size ? size : 1);
}
void* operator new[](std::size_t size, const std::nothrow_t& tag) noexcept {
  return ::operator new(size, tag);
}
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace atcsim {
namespace {

using testing::Call;
using testing::MakeRequest;
using testing::NewRequest;
using testing::ReencodeStep;
using testing::SetActions;

// Whether hello lists `capability` (a hello reply carries no frames).
bool Advertises(Service* service, const std::string& capability) {
  v1::Request hello = NewRequest();
  hello.mutable_hello();
  const v1::Response hi = Call(service, hello);
  CHECK(service->reply_frames().empty());
  for (const std::string& c : hi.hello().capabilities()) {
    if (c == capability) return true;
  }
  return false;
}

TEST_CASE("Hello reports version, capabilities and envs") {
  Service service(ServiceOptions{});
  v1::Request r = NewRequest(9);
  r.mutable_hello()->set_client_name("test");
  v1::Response resp = Call(&service, r);
  CHECK(resp.request_id() == 9);
  CHECK(resp.status().code() == v1::OK);
  CHECK(resp.hello().protocol_version() == 1);
  CHECK(resp.hello().env_names_size() == 5);
}

TEST_CASE("Make, reset, step and close a pool") {
  Service service(ServiceOptions{});
  v1::Response made = Call(&service, MakeRequest("SA", 6, 3));
  REQUIRE(made.status().code() == v1::OK);
  const uint64_t pool = made.make().pool_id();
  CHECK(made.make().spec().num_agents() == 6);
  CHECK(made.make().spec().obs_dim() == 36);

  v1::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(pool);
  v1::Response rr = Call(&service, reset);
  REQUIRE(rr.status().code() == v1::OK);
  CHECK(rr.reset().obs().data().size() == 3 * 6 * 36 * 4);
  CHECK(rr.reset().env_ids_size() == 3);

  v1::Request step = NewRequest();
  step.mutable_step()->set_pool_id(pool);
  step.mutable_step()->add_env_ids(2);
  SetActions(step.mutable_step()->mutable_actions(), 1, 6, 2, -1.0f);
  v1::Response sr = Call(&service, step);
  REQUIRE(sr.status().code() == v1::OK);
  CHECK(sr.step().obs().shape_size() == 3);
  CHECK(sr.step().obs().shape(0) == 1);
  CHECK(sr.step().env_ids(0) == 2);

  v1::Request stats = NewRequest();
  stats.mutable_stats();
  v1::Response st = Call(&service, stats);
  CHECK(st.stats().pools() == 1);
  CHECK(st.stats().envs() == 3);
  CHECK(st.stats().env_steps() == 1);
  CHECK(st.stats().agent_steps() == 6);

  v1::Request close = NewRequest();
  close.mutable_close()->set_pool_id(pool);
  CHECK(Call(&service, close).status().code() == v1::OK);
  CHECK(service.num_pools() == 0);
  CHECK(Call(&service, close).status().code() == v1::NOT_FOUND);
}

TEST_CASE("A policy request returns the server-side policy's actions and changes nothing") {
  Service service(ServiceOptions{});
  v1::Request hello = NewRequest();
  hello.mutable_hello();
  const v1::Response hi = Call(&service, hello);
  REQUIRE(hi.hello().policies_size() == 2);
  CHECK(hi.hello().policies(0) == "mvp");
  CHECK(hi.hello().policies(1) == "geometric");
  CHECK(Advertises(&service, "policies"));
  const uint64_t pool = Call(&service, MakeRequest("SA", 6, 3)).make().pool_id();
  v1::Request policy = NewRequest();
  policy.mutable_policy()->set_pool_id(pool);
  policy.mutable_policy()->set_policy("mvp");
  v1::Response refused = Call(&service, policy);
  CHECK(refused.status().code() == v1::FAILED_PRECONDITION);
  CHECK(refused.status().message() == "env 0 has not been reset");
  v1::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(pool);
  for (uint64_t seed : {4, 5, 6}) reset.mutable_reset()->add_seeds(seed);
  const v1::Response before = Call(&service, reset);
  policy.mutable_policy()->add_env_ids(2);
  policy.mutable_policy()->add_env_ids(0);
  const v1::Response got = Call(&service, policy);
  REQUIRE(got.status().code() == v1::OK);
  const v1::Tensor& actions = got.policy().actions();
  CHECK(actions.dtype() == v1::FLOAT32);
  REQUIRE(actions.shape_size() == 3);
  CHECK(actions.shape(0) == 2);
  CHECK(actions.shape(1) == 6);
  CHECK(actions.shape(2) == 2);
  CHECK(actions.data().size() == 2 * 6 * 2 * sizeof(float));
  policy.mutable_policy()->set_policy("bluesky");
  const v1::Response unknown = Call(&service, policy);
  CHECK(unknown.status().code() == v1::NOT_FOUND);
  CHECK(unknown.status().field() == "policy");
  CHECK(unknown.status().message() == "policy=bluesky: unknown policy; known: mvp, geometric");
  policy.mutable_policy()->set_policy("mvp");
  policy.mutable_policy()->set_pool_id(pool + 7);
  CHECK(Call(&service, policy).status().code() == v1::NOT_FOUND);
  // Nothing stepped: a step after it is the step after the reset.
  v1::Request step = NewRequest();
  step.mutable_step()->set_pool_id(pool);
  SetActions(step.mutable_step()->mutable_actions(), 3, 6, 2, -1.0f);
  const std::string after_policy = Call(&service, step).step().obs().data();
  Call(&service, reset);
  CHECK(Call(&service, step).step().obs().data() == after_policy);
  CHECK(before.status().code() == v1::OK);
}

TEST_CASE("Over the unsent-reply cap, steps and resets are refused and change nothing") {
  ServiceOptions options;
  options.max_unsent_reply_bytes = 1000;
  Service service(options);
  Service twin(options);
  const uint64_t pool = Call(&service, MakeRequest("SA", 6, 2)).make().pool_id();
  REQUIRE(Call(&twin, MakeRequest("SA", 6, 2)).make().pool_id() == pool);
  v1::Request reset = NewRequest(2);
  reset.mutable_reset()->set_pool_id(pool);
  v1::Request step = NewRequest(3);
  step.mutable_step()->set_pool_id(pool);
  SetActions(step.mutable_step()->mutable_actions(), 2, 6, 2, 0.5f);
  REQUIRE(Call(&service, reset).status().code() == v1::OK);
  REQUIRE(Call(&twin, reset).status().code() == v1::OK);

  // The caller's count of what the client has not taken yet, as the socket loop passes it.
  const auto call = [&service](const v1::Request& request, uint64_t unsent) {
    const std::string bytes = request.SerializeAsString();
    v1::Response response;
    REQUIRE(response.ParseFromString(
        service.Handle("client-a", bytes.data(), bytes.size(), 0, unsent)));
    return response;
  };
  for (const v1::Request* request : {&step, &reset}) {
    const v1::Response refused = call(*request, 1001);
    CHECK(refused.status().code() == v1::RESOURCE_EXHAUSTED);
    CHECK(refused.request_id() == request->request_id());
    CHECK_THAT(refused.status().message(), Catch::Contains("1001 bytes") &&
                                               Catch::Contains("cap of 1000") &&
                                               Catch::Contains("--max-unsent-reply-bytes"));
  }
  // Small replies still go: the client can ask what is wrong and close its pools.
  v1::Request stats = NewRequest(4);
  stats.mutable_stats();
  CHECK(call(stats, 1 << 30).status().code() == v1::OK);
  CHECK(call(NewRequest(5), 1 << 30).status().code() == v1::PROTOCOL);  // no body: as ever
  v1::Request hello = NewRequest(6);
  hello.mutable_hello();
  CHECK(call(hello, 1 << 30).status().code() == v1::OK);
  // At the cap exactly it is not over it; the step is the twin's first too.
  const v1::Response stepped = call(step, 1000);
  REQUIRE(stepped.status().code() == v1::OK);
  CHECK(stepped.step().SerializeAsString() == Call(&twin, step).step().SerializeAsString());
}

TEST_CASE("Stats say how long requests took to handle and replies to send") {
  Service service(ServiceOptions{});
  v1::Request stats = NewRequest();
  stats.mutable_stats();
  const auto seconds_since = [](std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  const auto t0 = std::chrono::steady_clock::now();
  const v1::StatsResponse first = Call(&service, stats).stats();
  CHECK(first.handle_s() == 0);  // up to the start of the stats request itself
  CHECK(first.send_s() == 0);
  const v1::Response made = Call(&service, MakeRequest("SA", 10, 4));
  REQUIRE(made.status().code() == v1::OK);
  const uint64_t pool = made.make().pool_id();
  v1::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(pool);
  REQUIRE(Call(&service, reset).status().code() == v1::OK);
  v1::Request step = NewRequest();
  step.mutable_step()->set_pool_id(pool);
  SetActions(step.mutable_step()->mutable_actions(), 4, 10, 2, 0.0f);
  for (int k = 0; k < 20; ++k) REQUIRE(Call(&service, step).status().code() == v1::OK);
  v1::Request bad = NewRequest();
  bad.mutable_step()->set_pool_id(pool + 100);
  CHECK(Call(&service, bad).status().code() == v1::NOT_FOUND);
  const v1::StatsResponse second = Call(&service, stats).stats();
  const double wall = seconds_since(t0);
  CHECK(second.handle_s() > 0);
  CHECK(second.handle_s() <= wall);  // the handler's own clock, inside this test's
  CHECK(second.send_s() == 0);       // only a server's socket loop sends
  service.AddSendSeconds(0.25);
  service.AddSendSeconds(0.5);
  const v1::StatsResponse third = Call(&service, stats).stats();
  CHECK(third.send_s() == 0.75);
  CHECK(third.handle_s() > second.handle_s());  // the stats request before it counts too
}

// Each tensor of batch `a` beside the same tensor of batch `b`, in the packed layout's order.
std::vector<std::pair<const v1::Tensor*, const v1::Tensor*>> TensorPairs(const v1::Batch& a,
                                                                         const v1::Batch& b) {
  return {{&a.obs(), &b.obs()},
          {&a.reward(), &b.reward()},
          {&a.terminated(), &b.terminated()},
          {&a.truncated(), &b.truncated()},
          {&a.active(), &b.active()},
          {&a.present(), &b.present()},
          {&a.autoreset(), &b.autoreset()},
          {&a.state(), &b.state()}};
}

TEST_CASE("A packed_tensors pool sends every tensor in one blob, byte for byte the inline ones") {
  // 3 envs x 7 aircraft: a blob of a few KB, inside the message. 16 envs x 20 aircraft: over
  // 32 KiB, in a frame of its own.
  const int envs = GENERATE(3, 16);
  const int aircraft = envs == 3 ? 7 : 20;
  Service service(ServiceOptions{});
  v1::Request packed_make = MakeRequest("PA", aircraft, envs);
  packed_make.mutable_make()->set_packed_tensors(true);
  packed_make.mutable_make()->set_tensor_frames(true);  // packed wins
  packed_make.mutable_make()->set_with_state(true);
  v1::Request inline_make = MakeRequest("PA", aircraft, envs);
  inline_make.mutable_make()->set_with_state(true);
  const uint64_t packed = Call(&service, packed_make).make().pool_id();
  const uint64_t inline_pool = Call(&service, inline_make).make().pool_id();

  for (const bool reset : {true, false}) {
    v1::Request r = NewRequest();
    if (reset) {
      r.mutable_reset()->set_pool_id(inline_pool);
    } else {
      r.mutable_step()->set_pool_id(inline_pool);
      SetActions(r.mutable_step()->mutable_actions(), envs, aircraft, 1, 0.5f);
    }
    const v1::Response want = Call(&service, r);
    REQUIRE(want.status().code() == v1::OK);
    CHECK(service.reply_frames().empty());
    if (reset) {
      r.mutable_reset()->set_pool_id(packed);
    } else {
      r.mutable_step()->set_pool_id(packed);
    }
    const v1::Response got = Call(&service, r);
    REQUIRE(got.status().code() == v1::OK);
    const v1::Batch& w = reset ? want.reset() : want.step();
    const v1::Batch& g = reset ? got.reset() : got.step();
    CHECK(w.packed().empty());
    // The blob: the message's packed field, or the frame assembled from the reply's pieces.
    std::string blob = g.packed();
    const uint32_t frame = blob.empty() ? 1 : 0;
    CHECK(blob.empty() == (envs == 16));
    for (const TensorFrame& piece : service.reply_frames()) {
      CHECK(piece.frame == 1);
      CHECK(piece.offset >= blob.size());
      blob.resize(piece.offset, '\0');
      blob.append(static_cast<const char*>(piece.data), piece.size);
    }
    CHECK((blob.size() < kTensorFrameMinBytes) == (envs == 3));
    // A frame's worth is handed over in the observations' block, already assembled, once.
    size_t block_bytes = 0;
    void* block = service.TakeFrameBlock(1, &block_bytes);
    if (envs == 16) {
      REQUIRE(block != nullptr);
      CHECK(block_bytes == blob.size());
      CHECK(std::memcmp(block, blob.data(), blob.size()) == 0);
      CHECK(service.TakeFrameBlock(1, &block_bytes) == nullptr);
      FreeFloatBlock(block);
    } else {
      CHECK(block == nullptr);
    }
    size_t end = 0;
    for (const auto& [t, inline_t] : TensorPairs(g, w)) {
      const std::string& bytes = inline_t->data();
      CHECK(t->frame() == frame);
      CHECK(t->data().empty());
      CHECK(t->dtype() == inline_t->dtype());
      CHECK(t->offset() % kPackedAlignment == 0);
      CHECK(t->offset() >= end);
      CHECK(t->offset() < end + kPackedAlignment);  // no more padding than the alignment needs
      for (size_t k = end; k < t->offset(); ++k) CHECK(blob[k] == 0);
      end = t->offset() + bytes.size();
      REQUIRE(end <= blob.size());
      CHECK(blob.compare(t->offset(), bytes.size(), bytes) == 0);
    }
    CHECK(end == blob.size());
  }
  CHECK(Advertises(&service, "packed_tensors"));
}

TEST_CASE("A packed batch reply in the message is the bytes protobuf writes for it") {
  // Such replies are written from a template, not by protobuf (Service::SpliceBatch). Through
  // resets, steps of the whole pool and of subsets (a template for each set of ids),
  // autoresets and episode metrics, with and without state, each must parse to what the inline
  // twin pool replies and serialise back to the same bytes.
  const bool with_state = GENERATE(false, true);
  Service service(ServiceOptions{});
  std::vector<uint64_t> pools;
  for (const bool packed : {true, false}) {
    v1::Request make = MakeRequest("SA", 4, 3);
    make.mutable_make()->set_packed_tensors(packed);
    make.mutable_make()->set_with_state(with_state);
    (*make.mutable_make()->mutable_config()->mutable_params())["max_time_s"] = 8 * 10;
    const v1::Response made = Call(&service, make);
    REQUIRE(made.status().code() == v1::OK);
    pools.push_back(made.make().pool_id());
  }
  // Runs of one set of ids, then two halves in turn (the two templates a pool keeps), then
  // three sets in turn (each evicting the oldest).
  const std::vector<std::vector<uint32_t>> subsets = {{}, {}, {2, 0}, {1}, {}, {0, 1, 2}};
  const std::vector<std::vector<uint32_t>> halves = {{0}, {2, 1}};
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> uniform(-1.0f, 1.0f);
  int episodes = 0;
  for (int k = 0; k < 200; ++k) {
    const std::vector<uint32_t>& ids = k < 100   ? subsets[(k / 3) % subsets.size()]
                                       : k < 150 ? halves[k % 2]
                                                 : subsets[k % 3 + 2];
    const uint64_t request_id = k % 5 == 0 ? 0 : k % 5 == 1 ? UINT64_MAX : 100 + k;
    const bool reset = k % 37 == 0;
    std::vector<float> actions((ids.empty() ? 3 : ids.size()) * 4 * 2);
    for (float& a : actions) a = uniform(rng);
    std::vector<v1::Response> replies;
    for (const uint64_t pool : pools) {
      v1::Request r = NewRequest(request_id);
      if (reset) {
        r.mutable_reset()->set_pool_id(pool);
        for (uint32_t id : ids) r.mutable_reset()->add_env_ids(id);
      } else {
        r.mutable_step()->set_pool_id(pool);
        for (uint32_t id : ids) r.mutable_step()->add_env_ids(id);
        v1::Tensor* t = r.mutable_step()->mutable_actions();
        t->set_dtype(v1::FLOAT32);
        for (size_t d : {actions.size() / 8, size_t{4}, size_t{2}}) t->add_shape(d);
        t->set_data(actions.data(), actions.size() * sizeof(float));
      }
      const std::string bytes = r.SerializeAsString();
      const std::string reply = service.Handle("client-a", bytes.data(), bytes.size(), 0);
      CHECK(service.reply_frames().empty());
      replies.emplace_back();
      REQUIRE(replies.back().ParseFromString(reply));
      INFO("request " << k << (pool == pools[0] ? ", packed" : ", inline"));
      REQUIRE(replies.back().status().code() == v1::OK);
      CHECK(replies.back().SerializeAsString() == reply);
    }
    const v1::Batch& g = reset ? replies[0].reset() : replies[0].step();
    const v1::Batch& w = reset ? replies[1].reset() : replies[1].step();
    INFO("request " << k);
    CHECK(replies[0].request_id() == request_id);
    CHECK(g.env_ids().size() == w.env_ids().size());
    CHECK(std::equal(g.env_ids().begin(), g.env_ids().end(), w.env_ids().begin()));
    REQUIRE(g.episodes_size() == w.episodes_size());
    for (int e = 0; e < g.episodes_size(); ++e) {
      CHECK(g.episodes(e).SerializeAsString() == w.episodes(e).SerializeAsString());
    }
    episodes += g.episodes_size();
    CHECK(g.has_state() == with_state);
    for (const auto& [t, inline_t] : TensorPairs(g, w)) {
      CHECK(t->frame() == 0);
      CHECK(t->dtype() == inline_t->dtype());
      CHECK(t->shape_size() == inline_t->shape_size());
      REQUIRE(t->offset() + inline_t->data().size() <= g.packed().size());
      CHECK(g.packed().compare(t->offset(), inline_t->data().size(), inline_t->data()) == 0);
    }
  }
  CHECK(episodes > 20);
}

// The packed blob of the last reply of a packed_tensors pool: its packed field, or the frame
// assembled from the service's pieces.
std::string AssembledBlob(const Service& service, const v1::Batch& batch) {
  std::string blob = batch.packed();
  for (const TensorFrame& piece : service.reply_frames()) {
    blob.resize(piece.offset, '\0');
    blob.append(static_cast<const char*>(piece.data), piece.size);
  }
  return blob;
}

// Maps a pool's shared memory by name, as a client on the same machine does; null on failure.
const char* MapShared(const v1::SharedMemory& shared) {
  const int fd = shm_open(shared.name().c_str(), O_RDONLY, 0);
  if (fd < 0) return nullptr;
  void* data = mmap(nullptr, shared.slots() * shared.slot_bytes(), PROT_READ, MAP_SHARED, fd, 0);
  close(fd);
  return data == MAP_FAILED ? nullptr : static_cast<const char*>(data);
}

bool NameExists(const std::string& name) {
  const int fd = shm_open(name.c_str(), O_RDONLY, 0);
  if (fd >= 0) close(fd);
  return fd >= 0;
}

TEST_CASE("A shared-memory pool writes the packed blob into the slot a request names") {
  // A blob of a few KB (a packed pool sends it inside the message) and one over 32 KiB (in a
  // frame): in a slot, both are the same bytes.
  const int envs = GENERATE(3, 16);
  const int aircraft = envs == 3 ? 7 : 20;
  Service service(ServiceOptions{});
  v1::Request shared_make = MakeRequest("PA", aircraft, envs);
  shared_make.mutable_make()->set_shared_memory_slots(3);
  shared_make.mutable_make()->set_with_state(true);
  v1::Request packed_make = MakeRequest("PA", aircraft, envs);
  packed_make.mutable_make()->set_packed_tensors(true);
  packed_make.mutable_make()->set_with_state(true);
  const v1::MakeResponse made = Call(&service, shared_make).make();
  const uint64_t pool = made.pool_id();
  const uint64_t reference = Call(&service, packed_make).make().pool_id();
  const v1::SharedMemory& shared = made.shared_memory();
  CHECK(shared.slots() == 3);
  CHECK(shared.slot_bytes() % 64 == 0);
  CHECK(shared.name().rfind("/atcsim-", 0) == 0);
  const char* slots = MapShared(shared);
  REQUIRE(slots != nullptr);

  // Each request goes to the shared pool (with a slot or without) and to the reference pool;
  // the shared one's blob must be the reference's, byte for byte.
  const auto both = [&](bool reset, int slot) {
    v1::Request r = NewRequest(7);
    if (reset) {
      r.mutable_reset();
    } else {
      SetActions(r.mutable_step()->mutable_actions(), envs, aircraft, 1, 0.5f);
    }
    const auto set_pool = [&](uint64_t id) {
      reset ? r.mutable_reset()->set_pool_id(id) : r.mutable_step()->set_pool_id(id);
    };
    set_pool(reference);
    const v1::Response want = Call(&service, r);
    REQUIRE(want.status().code() == v1::OK);
    const std::string want_blob = AssembledBlob(service, reset ? want.reset() : want.step());
    set_pool(pool);
    if (slot >= 0) r.set_reply_slot(slot);
    const v1::Response got = Call(&service, r);
    REQUIRE(got.status().code() == v1::OK);
    const v1::Batch& g = reset ? got.reset() : got.step();
    const v1::Batch& w = reset ? want.reset() : want.step();
    CHECK(g.env_ids_size() == envs);
    CHECK(g.episodes_size() == w.episodes_size());
    if (slot < 0) {  // no slot: the packed pool's reply
      CHECK_FALSE(g.has_shared_slot());
      CHECK(AssembledBlob(service, g) == want_blob);
      return;
    }
    REQUIRE(g.has_shared_slot());
    CHECK(g.shared_slot() == static_cast<uint32_t>(slot));
    CHECK(g.packed().empty());
    CHECK(service.reply_frames().empty());  // nothing goes on the socket but the message
    size_t block_bytes = 0;
    CHECK(service.TakeFrameBlock(1, &block_bytes) == nullptr);
    REQUIRE(want_blob.size() <= shared.slot_bytes());
    CHECK(std::memcmp(slots + slot * shared.slot_bytes(), want_blob.data(), want_blob.size()) == 0);
    for (const v1::Tensor* t : {&g.obs(), &g.reward(), &g.active(), &g.autoreset(), &g.state()}) {
      CHECK(t->frame() == 0);
      CHECK(t->data().empty());
    }
    CHECK(g.obs().offset() == w.obs().offset());
    CHECK(g.state().offset() == w.state().offset());
  };

  CHECK(NameExists(shared.name()));
  both(/*reset=*/true, 2);
  // Named once, the object's name goes: nothing is left if the server dies from here on.
  CHECK_FALSE(NameExists(shared.name()));
  both(/*reset=*/false, -1);
  both(/*reset=*/false, 0);
  both(/*reset=*/false, 0);
  for (size_t k = 0; k < shared.slot_bytes(); ++k) {
    REQUIRE(slots[shared.slot_bytes() + k] == 0);  // slot 1 was never named
  }

  SECTION("a bad slot is refused, naming it, and neither pool nor slot changes") {
    v1::Request r = NewRequest(8);
    r.mutable_step()->set_pool_id(pool);
    SetActions(r.mutable_step()->mutable_actions(), envs, aircraft, 1, 0.5f);
    const std::string slot0(slots, shared.slot_bytes());
    for (uint32_t bad : {3u, 64u, 4000000000u}) {
      r.set_reply_slot(bad);
      const v1::Response refused = Call(&service, r);
      CHECK(refused.status().code() == v1::INVALID_ARGUMENT);
      CHECK_THAT(refused.status().message(), Catch::Contains("reply_slot=" + std::to_string(bad)));
      CHECK_THAT(refused.status().message(), Catch::Contains("3 slots"));
    }
    CHECK(std::string(slots, shared.slot_bytes()) == slot0);
    both(/*reset=*/false, 0);  // still in step with the reference pool
  }
  SECTION("a slot for a pool without shared memory, or on another request, is refused") {
    v1::Request r = NewRequest(9);
    r.mutable_step()->set_pool_id(reference);
    SetActions(r.mutable_step()->mutable_actions(), envs, aircraft, 1, 0.5f);
    r.set_reply_slot(0);
    const v1::Response refused = Call(&service, r);
    CHECK(refused.status().code() == v1::INVALID_ARGUMENT);
    CHECK_THAT(refused.status().message(), Catch::Contains("without shared_memory_slots"));
    v1::Request close = NewRequest(10);
    close.mutable_close()->set_pool_id(pool);
    close.set_reply_slot(0);
    const v1::Response not_closed = Call(&service, close);
    CHECK(not_closed.status().code() == v1::INVALID_ARGUMENT);
    CHECK_THAT(not_closed.status().message(), Catch::Contains("reset and step requests only"));
    CHECK(service.num_pools() == 2);
    both(/*reset=*/false, 1);  // neither pool moved
  }
  munmap(const_cast<char*>(slots), shared.slots() * shared.slot_bytes());
  CHECK(Advertises(&service, "shared_memory"));
}

TEST_CASE("Shared memory over the slot or byte caps is refused and makes no pool") {
  ServiceOptions options;
  v1::Request make = MakeRequest("SA", 20, 64);
  make.mutable_make()->set_shared_memory_slots(4);
  {
    Service probe(options);
    const v1::MakeResponse made = Call(&probe, make).make();
    options.max_shared_memory_bytes = 4 * made.shared_memory().slot_bytes();  // room for one
    CHECK(made.shared_memory().slot_bytes() >= 64 * 20 * (36 + 1) * 4);
  }
  Service service(options);
  SECTION("more than kMaxSharedMemorySlots") {
    make.mutable_make()->set_shared_memory_slots(kMaxSharedMemorySlots + 1);
    const v1::Response refused = Call(&service, make);
    CHECK(refused.status().code() == v1::INVALID_ARGUMENT);
    CHECK_THAT(refused.status().message(), Catch::Contains("make.shared_memory_slots=65"));
    CHECK(refused.status().field() == "make.shared_memory_slots");
    CHECK(service.num_pools() == 0);
  }
  SECTION("past the bytes cap, until a pool that holds shared memory closes") {
    const v1::Response first = Call(&service, make);
    REQUIRE(first.status().code() == v1::OK);
    const v1::Response second = Call(&service, make);
    CHECK(second.status().code() == v1::RESOURCE_EXHAUSTED);
    CHECK_THAT(second.status().message(), Catch::Contains("--max-shared-memory-bytes"));
    // What a client that asked for slots by default retries without them on.
    CHECK(second.status().field() == "make.shared_memory_slots");
    CHECK(service.num_pools() == 1);
    CHECK(NameExists(first.make().shared_memory().name()));
    v1::Request close = NewRequest();
    close.mutable_close()->set_pool_id(first.make().pool_id());
    REQUIRE(Call(&service, close).status().code() == v1::OK);
    CHECK_FALSE(NameExists(first.make().shared_memory().name()));  // closing unlinks it
    CHECK(Call(&service, make).status().code() == v1::OK);
  }
}

TEST_CASE("A steady stream of steps allocates nothing") {
  // Steps come in protobuf's own encoding, which ReadStepRequest reads in place: not even the
  // actions are copied into a parsed message's string.
  // 16 envs x 20 aircraft: tensor_frames sends the observations in a frame, packed everything.
  const int layout = GENERATE(0, 1, 2);  // inline, tensor_frames, packed_tensors
  Service service(ServiceOptions{});
  v1::Request make = MakeRequest("SA", 20, 16);
  make.mutable_make()->set_tensor_frames(layout == 1);
  make.mutable_make()->set_packed_tensors(layout == 2);
  const v1::Response made = Call(&service, make);
  REQUIRE(made.status().code() == v1::OK);
  v1::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(made.make().pool_id());
  REQUIRE(Call(&service, reset).status().code() == v1::OK);
  v1::Request step = NewRequest();
  step.mutable_step()->set_pool_id(made.make().pool_id());
  SetActions(step.mutable_step()->mutable_actions(), 16, made.make().spec().num_agents(),
             made.make().spec().action_dim(), 0.0f);
  const std::string bytes = step.SerializeAsString();
  int counted = 0;
  for (int k = 0; k < 40; ++k) {
    g_allocations = 0;
    g_count_allocations = k >= 5;  // the first steps grow the kept buffers
    const std::string& reply = service.Handle("client-a", bytes.data(), bytes.size(), 0);
    g_count_allocations = false;
    v1::Response response;
    REQUIRE(response.ParseFromString(reply));
    REQUIRE(response.status().code() == v1::OK);
    // A finished episode's metrics and an autoreset's scenario do allocate; every such step
    // carries episode metrics (an autoreset those of the episode it closes). With frames, the
    // observations' block goes with the reply and the next step mallocs a new one (not counted
    // here: the server's frame message it replaces was a malloc too).
    if (k < 5 || response.step().episodes_size() > 0) continue;
    INFO("step " << k << ", layout " << layout);
    CHECK(g_allocations == 0);
    ++counted;
  }
  CHECK(counted >= 20);
}

TEST_CASE("A tensor_frames pool sends big tensors out of band, byte for byte the inline ones") {
  Service service(ServiceOptions{});
  // 16 envs x 20 aircraft x 36 features x 4 B = 46 KB of observations: over the 32 KiB line.
  v1::Request framed_make = MakeRequest("SA", 20, 16);
  framed_make.mutable_make()->set_tensor_frames(true);
  const uint64_t framed = Call(&service, framed_make).make().pool_id();
  const uint64_t inline_pool = Call(&service, MakeRequest("SA", 20, 16)).make().pool_id();

  v1::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(inline_pool);
  v1::Response inline_reset = Call(&service, reset);
  REQUIRE(inline_reset.status().code() == v1::OK);
  CHECK(service.reply_frames().empty());
  CHECK(inline_reset.reset().obs().frame() == 0);

  reset.mutable_reset()->set_pool_id(framed);
  v1::Response framed_reset = Call(&service, reset);
  REQUIRE(framed_reset.status().code() == v1::OK);
  REQUIRE(service.reply_frames().size() == 1);  // only the observations are that big
  const v1::Tensor& obs = framed_reset.reset().obs();
  CHECK(obs.frame() == 1);
  CHECK(obs.data().empty());
  CHECK(obs.shape(0) == 16);
  const TensorFrame& frame = service.reply_frames()[0];
  const std::string& want = inline_reset.reset().obs().data();
  REQUIRE(frame.size == want.size());
  CHECK(std::memcmp(frame.data, want.data(), want.size()) == 0);
  CHECK(framed_reset.reset().reward().frame() == 0);  // small tensors stay inline
  CHECK(framed_reset.reset().reward().data() == inline_reset.reset().reward().data());
  size_t block_bytes = 0;
  CHECK(service.TakeFrameBlock(2, &block_bytes) == nullptr);  // no such frame
  void* block = service.TakeFrameBlock(1, &block_bytes);      // the observations' block
  REQUIRE(block != nullptr);
  CHECK(block_bytes == want.size());
  CHECK(std::memcmp(block, want.data(), want.size()) == 0);
  FreeFloatBlock(block);
  // The pool's next reply is built in a new block; both pools reset to their next seeds.
  REQUIRE(Call(&service, reset).status().code() == v1::OK);
  block = service.TakeFrameBlock(1, &block_bytes);
  REQUIRE(block != nullptr);
  reset.mutable_reset()->set_pool_id(inline_pool);
  inline_reset = Call(&service, reset);
  REQUIRE(inline_reset.status().code() == v1::OK);
  REQUIRE(block_bytes == inline_reset.reset().obs().data().size());
  CHECK(std::memcmp(block, inline_reset.reset().obs().data().data(), block_bytes) == 0);
  FreeFloatBlock(block);

  // Errors and small replies carry no frames.
  v1::Request bad = NewRequest();
  bad.mutable_reset()->set_pool_id(999);
  CHECK(Call(&service, bad).status().code() == v1::NOT_FOUND);
  CHECK(service.reply_frames().empty());
  CHECK(Advertises(&service, "tensor_frames"));
}

TEST_CASE("Bad requests get an error naming the problem and change nothing") {
  ServiceOptions options;
  options.max_envs_per_pool = 8;
  options.max_aircraft = 30;
  options.max_request_bytes = 4096;
  Service service(options);
  v1::Response made = Call(&service, MakeRequest("SA", 5, 2));
  const uint64_t pool = made.make().pool_id();
  v1::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(pool);
  REQUIRE(Call(&service, reset).status().code() == v1::OK);

  SECTION("garbage bytes") {
    const char junk[] = "\xff\xff\xff\xff garbage";
    v1::Response resp;
    REQUIRE(resp.ParseFromString(service.Handle("client-a", junk, sizeof junk, 0)));
    CHECK(resp.status().code() == v1::PROTOCOL);
  }
  SECTION("wrong protocol version") {
    v1::Request r = NewRequest();
    r.set_protocol_version(7);
    r.mutable_hello();
    v1::Response resp = Call(&service, r);
    CHECK(resp.status().code() == v1::PROTOCOL);
    CHECK_THAT(resp.status().message(), Catch::Contains("protocol_version=7"));
    CHECK(resp.status().field() == "protocol_version");
  }
  SECTION("no body") {
    const v1::Response resp = Call(&service, NewRequest());
    CHECK(resp.status().code() == v1::PROTOCOL);
    CHECK(resp.status().field().empty());  // about no one field
  }
  SECTION("unknown pool and another client's pool") {
    v1::Request r = NewRequest();
    r.mutable_reset()->set_pool_id(999);
    CHECK(Call(&service, r).status().code() == v1::NOT_FOUND);
    CHECK(Call(&service, reset, "client-b").status().code() == v1::NOT_FOUND);
  }
  SECTION("unknown env id") {
    v1::Request r = NewRequest();
    r.mutable_step()->set_pool_id(pool);
    r.mutable_step()->add_env_ids(5);
    SetActions(r.mutable_step()->mutable_actions(), 1, 5, 2, 0.0f);
    v1::Response resp = Call(&service, r);
    CHECK(resp.status().code() == v1::NOT_FOUND);
    CHECK_THAT(resp.status().message(), Catch::Contains("env_ids[0]=5"));
  }
  SECTION("wrong shape, dtype, NaN, out of bounds") {
    v1::Request r = NewRequest();
    r.mutable_step()->set_pool_id(pool);
    SetActions(r.mutable_step()->mutable_actions(), 2, 5, 1, 0.0f);
    const v1::Response shape = Call(&service, r);
    CHECK_THAT(shape.status().message(), Catch::Contains("actions.shape"));
    CHECK(shape.status().field() == "actions.shape");
    SetActions(r.mutable_step()->mutable_actions(), 2, 5, 2, 0.0f);
    r.mutable_step()->mutable_actions()->set_dtype(v1::UINT8);
    CHECK_THAT(Call(&service, r).status().message(), Catch::Contains("actions.dtype"));
    SetActions(r.mutable_step()->mutable_actions(), 2, 5, 2, NAN);
    CHECK_THAT(Call(&service, r).status().message(), Catch::Contains("nan"));
    SetActions(r.mutable_step()->mutable_actions(), 2, 5, 2, 2.0f);
    CHECK_THAT(Call(&service, r).status().message(), Catch::Contains("within [-1, 1]"));
  }
  SECTION("over the caps") {
    const v1::Response envs = Call(&service, MakeRequest("SA", 5, 9));
    CHECK(envs.status().code() == v1::RESOURCE_EXHAUSTED);
    CHECK(envs.status().field() == "make.num_envs");
    const v1::Response aircraft = Call(&service, MakeRequest("SA", 31, 1));
    CHECK(aircraft.status().code() == v1::RESOURCE_EXHAUSTED);
    CHECK(aircraft.status().field() == "scenario.num_aircraft");
    std::string big(5000, 'x');
    v1::Response resp;
    REQUIRE(resp.ParseFromString(service.Handle("client-a", big.data(), big.size(), 0)));
    CHECK(resp.status().code() == v1::RESOURCE_EXHAUSTED);
  }
  SECTION("invalid configs") {
    v1::Request r = MakeRequest("SA", 1, 1);
    const v1::Response config = Call(&service, r);
    CHECK_THAT(config.status().message(), Catch::Contains("scenario.num_aircraft=1"));
    CHECK(config.status().field() == "scenario.num_aircraft");  // InvalidField names it
    r = MakeRequest("ZZ", 5, 1);
    CHECK(Call(&service, r).status().code() == v1::NOT_FOUND);
  }
  // Nothing moved: the pool's envs are still at step 0, and a good request works.
  CHECK(service.num_pools() == 1);
  v1::Request step = NewRequest();
  step.mutable_step()->set_pool_id(pool);
  SetActions(step.mutable_step()->mutable_actions(), 2, 5, 2, -1.0f);
  v1::Response ok = Call(&service, step);
  CHECK(ok.status().code() == v1::OK);
}

// Valid requests on `pool` that mutations start from: every kind, with maps, repeated fields,
// tensors and strings to corrupt.
std::vector<std::string> SeedRequests(uint64_t pool) {
  std::vector<v1::Request> requests;
  requests.push_back(NewRequest());
  requests.back().mutable_hello();
  requests.push_back(MakeRequest("SA", 5, 2));
  (*requests.back().mutable_make()->mutable_config()->mutable_params())["reward.priority"] = -0.1;
  requests.back().mutable_make()->set_packed_tensors(true);
  requests.push_back(NewRequest());
  requests.back().mutable_reset()->set_pool_id(pool);
  requests.back().mutable_reset()->add_seeds(11);
  requests.back().mutable_reset()->add_seeds(12);
  requests.push_back(NewRequest());
  requests.back().mutable_reset()->set_pool_id(pool);
  requests.back().mutable_reset()->set_scenario_set("test");
  requests.back().mutable_reset()->add_env_ids(1);
  requests.back().mutable_reset()->add_scenario_indices(3);
  for (float value : {-1.0f, 0.25f, 1.0f}) {
    requests.push_back(NewRequest());
    requests.back().mutable_step()->set_pool_id(pool);
    SetActions(requests.back().mutable_step()->mutable_actions(), 2, 5, 2, value);
  }
  requests.push_back(NewRequest());
  requests.back().mutable_step()->set_pool_id(pool);
  requests.back().mutable_step()->add_env_ids(1);
  SetActions(requests.back().mutable_step()->mutable_actions(), 1, 5, 2, 0.5f);
  requests.push_back(NewRequest());
  requests.back().mutable_policy()->set_pool_id(pool);
  requests.back().mutable_policy()->set_policy("mvp");
  requests.back().mutable_policy()->add_env_ids(1);
  std::vector<std::string> bytes;
  for (const v1::Request& r : requests) bytes.push_back(r.SerializeAsString());
  return bytes;
}

// One to three random edits: flip a bit, overwrite, insert or delete a byte, or cut the tail.
std::string Mutate(std::string bytes, std::mt19937_64* rng) {
  const int edits = 1 + static_cast<int>((*rng)() % 3);
  for (int e = 0; e < edits; ++e) {
    const size_t at = bytes.empty() ? 0 : (*rng)() % bytes.size();
    const char byte = static_cast<char>((*rng)() & 0xff);
    switch ((*rng)() % 5) {
      case 0:
        if (!bytes.empty()) bytes[at] ^= static_cast<char>(1 << ((*rng)() % 8));
        break;
      case 1:
        if (!bytes.empty()) bytes[at] = byte;
        break;
      case 2:
        bytes.insert(bytes.begin() + static_cast<long>(at), byte);
        break;
      case 3:
        if (!bytes.empty()) bytes.erase(at, 1);
        break;
      default:
        bytes.resize(at);
        break;
    }
  }
  return bytes;
}

// A reply's bytes with its maps in key order: protobuf writes a map in its hash order, which
// differs between two maps of the same entries.
std::string Canonical(const v1::Response& response) {
  std::string bytes;
  google::protobuf::io::StringOutputStream stream(&bytes);
  google::protobuf::io::CodedOutputStream out(&stream);
  out.SetSerializationDeterministic(true);
  REQUIRE(response.SerializeToCodedStream(&out));
  out.Trim();
  return bytes;
}

// Two services fed the same requests, except that the twin never sees one the first refused:
// if a refused request changed anything, the two would answer a later request differently.
TEST_CASE("Mutated requests always get a reply, and those refused change nothing") {
  ServiceOptions options;
  options.max_envs_per_pool = 8;
  options.max_aircraft = 30;
  options.max_pools_per_client = 4;
  Service service(options), twin(options);
  // A request that both must answer alike.
  auto both = [&](const v1::Request& request) {
    const v1::Response reply = Call(&service, request);
    REQUIRE(Canonical(Call(&twin, request)) == Canonical(reply));
    return reply;
  };
  auto fresh_pool = [&] {
    const v1::Response made = both(MakeRequest("SA", 5, 2));
    REQUIRE(made.status().code() == v1::OK);
    v1::Request reset = NewRequest();
    reset.mutable_reset()->set_pool_id(made.make().pool_id());
    REQUIRE(both(reset).status().code() == v1::OK);
    return made.make().pool_id();
  };
  uint64_t pool = fresh_pool();
  std::vector<std::string> seeds = SeedRequests(pool);
  std::mt19937_64 rng(20261216);
  int refused = 0, accepted = 0, pools_lost = 0;
  // protobuf logs every string field of invalid UTF-8 it parses; here that is hundreds of lines.
  const google::protobuf::LogSilencer quiet;
  for (int k = 0; k < 10000; ++k) {
    const std::string bytes = Mutate(seeds[rng() % seeds.size()], &rng);
    v1::Response reply;
    REQUIRE(reply.ParseFromString(service.Handle("client-a", bytes.data(), bytes.size(), 0)));
    if (reply.status().code() != v1::OK) {
      ++refused;
      CHECK_FALSE(reply.status().message().empty());
    } else {
      ++accepted;
      v1::Response twin_reply;
      REQUIRE(twin_reply.ParseFromString(twin.Handle("client-a", bytes.data(), bytes.size(), 0)));
      // Stats count requests and time them, which differ by design.
      if (reply.body_case() != v1::Response::kStats) {
        REQUIRE(Canonical(twin_reply) == Canonical(reply));
      }
    }
    if (k % 50 == 49) {
      // The probe: one good step of the same pool on both, answered bit for bit alike.
      v1::Request step = NewRequest();
      step.mutable_step()->set_pool_id(pool);
      SetActions(step.mutable_step()->mutable_actions(), 2, 5, 2, 0.75f);
      const v1::Response probe = both(step);
      if (probe.status().code() != v1::OK) {  // an accepted mutation closed it
        REQUIRE(probe.status().code() == v1::NOT_FOUND);
        ++pools_lost;
        pool = fresh_pool();
        seeds = SeedRequests(pool);
      }
    }
  }
  // Both paths ran often, or the test would prove little.
  CHECK(refused > 5000);
  CHECK(accepted > 300);
  CHECK(pools_lost < 30);
}

TEST_CASE("A step protobuf parses but the step reader declines is answered as the same step") {
  // Steps in protobuf's own encoding are read by ReadStepRequest; the same steps re-encoded
  // (fields reversed, shape and ids unpacked) go through protobuf. Two services, one fed each,
  // must reply byte for byte alike, refusals included.
  const bool packed = GENERATE(false, true);
  Service direct(ServiceOptions{}), parsed(ServiceOptions{});
  v1::Request make = MakeRequest("SA", 5, 3);
  make.mutable_make()->set_packed_tensors(packed);
  // Episodes of 12 steps: autoresets and their metrics come through both paths too.
  (*make.mutable_make()->mutable_config()->mutable_params())["max_time_s"] = 12 * 10;
  uint64_t pool = 0;
  for (Service* service : {&direct, &parsed}) {
    const v1::Response made = Call(service, make);
    REQUIRE(made.status().code() == v1::OK);
    pool = made.make().pool_id();
    v1::Request reset = NewRequest();
    reset.mutable_reset()->set_pool_id(pool);
    REQUIRE(Call(service, reset).status().code() == v1::OK);
  }
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> uniform(-1.0f, 1.0f);
  StepRequestView view;
  int refused = 0, episodes = 0;
  for (int k = 0; k < 400; ++k) {
    v1::Request step = NewRequest(1000 + k);
    step.mutable_step()->set_pool_id(pool);
    int envs = 3;
    if (k % 7 == 3) {  // a subset, in an order of its own
      step.mutable_step()->add_env_ids(2);
      step.mutable_step()->add_env_ids(0);
      envs = 2;
    }
    std::vector<float> actions(static_cast<size_t>(envs) * 5 * 2);
    for (float& a : actions) a = uniform(rng);
    v1::Tensor* t = step.mutable_step()->mutable_actions();
    t->set_dtype(v1::FLOAT32);
    for (int d : {envs, 5, 2}) t->add_shape(d);
    t->set_data(actions.data(), actions.size() * sizeof(float));
    bool refuse = true;
    switch (k % 23) {  // refusals of each kind the step path names
      case 5:
        t->set_shape(1, 4);
        break;
      case 9:
        reinterpret_cast<float*>(t->mutable_data()->data())[3] = std::nanf("");
        break;
      case 13:
        step.mutable_step()->set_pool_id(pool + 1);
        break;
      case 17:
        step.set_reply_slot(0);
        break;
      case 19:
        step.set_protocol_version(kProtocolVersion + 1);
        break;
      case 21:
        step.mutable_step()->add_env_ids(7);
        break;
      default:
        refuse = false;
    }
    const std::string canonical = step.SerializeAsString(), reencoded = ReencodeStep(step);
    REQUIRE(ReadStepRequest(canonical.data(), canonical.size(), &view));
    REQUIRE_FALSE(ReadStepRequest(reencoded.data(), reencoded.size(), &view));
    const std::string a = direct.Handle("client-a", canonical.data(), canonical.size(), 0);
    const std::string b = parsed.Handle("client-a", reencoded.data(), reencoded.size(), 0);
    INFO("step " << k);
    REQUIRE(a == b);
    v1::Response reply;
    REQUIRE(reply.ParseFromString(a));
    CHECK((reply.status().code() != v1::OK) == refuse);
    refused += refuse;
    episodes += reply.step().episodes_size();
  }
  CHECK(refused > 90);
  CHECK(episodes > 40);
}

TEST_CASE("Idle pools are reclaimed after the timeout") {
  ServiceOptions options;
  options.idle_timeout_s = 10;
  Service service(options);
  Call(&service, MakeRequest("SA", 5, 2), "a", 0);
  Call(&service, MakeRequest("SA", 5, 2), "b", 8);
  CHECK(service.ReclaimIdle(5) == 0);
  CHECK(service.ReclaimIdle(11) == 1);
  CHECK(service.num_pools() == 1);
  CHECK(service.ReclaimIdle(19) == 1);
  CHECK(service.num_pools() == 0);
}

}  // namespace
}  // namespace atcsim

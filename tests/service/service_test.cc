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

using testing::ActionsFrame;
using testing::Call;
using testing::MakeRequest;
using testing::NewRequest;
using testing::Reply;
using testing::Send;
using testing::Step;

// Whether hello lists `capability` (a hello reply has no second frame).
bool Advertises(Service* service, const std::string& capability) {
  v2::Request hello = NewRequest();
  hello.mutable_hello();
  const Reply hi = Send(service, hello.SerializeAsString(), nullptr);
  CHECK_FALSE(hi.has_blob);
  for (const std::string& c : hi.response.hello().capabilities()) {
    if (c == capability) return true;
  }
  return false;
}

// The spec a wire config resolves to, as the service's pool has it.
EnvSpec SpecOf(const v2::Request& make) {
  EnvConfig config;
  REQUIRE(EnvConfigFromProto(make.make().config(), &config).ok());
  return MakeEnvSpec(config);
}

TEST_CASE("Hello reports version, capabilities and envs") {
  Service service(ServiceOptions{});
  v2::Request r = NewRequest(9);
  r.mutable_hello()->set_client_name("test");
  v2::Response resp = Call(&service, r);
  CHECK(resp.request_id() == 9);
  CHECK(resp.status().code() == v2::OK);
  CHECK(resp.hello().protocol_version() == 2);
  CHECK(resp.hello().env_names_size() == 5);
  CHECK(Advertises(&service, "shared_memory"));
  CHECK_FALSE(Advertises(&service, "packed_tensors"));  // version 1's layouts are gone
}

TEST_CASE("Make, reset, step and close a pool") {
  Service service(ServiceOptions{});
  const v2::Request make = MakeRequest("SA", 6, 3);
  v2::Response made = Call(&service, make);
  REQUIRE(made.status().code() == v2::OK);
  const uint64_t pool = made.make().pool_id();
  CHECK(made.make().spec().num_agents() == 6);
  CHECK(made.make().spec().obs_dim() == 36);
  CHECK_FALSE(made.make().has_shared_memory());

  v2::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(pool);
  const Reply rr = Send(&service, reset.SerializeAsString(), nullptr);
  REQUIRE(rr.response.status().code() == v2::OK);
  CHECK(rr.response.reset().num_envs() == 3);
  REQUIRE(rr.has_blob);
  CHECK(rr.blob.size() == MakeBlobLayout(SpecOf(make), 3, false).bytes);

  v2::Request step = NewRequest();
  step.mutable_step()->set_pool_id(pool);
  step.mutable_step()->add_env_ids(2);
  const Reply sr = Step(&service, step, ActionsFrame(1, 6, 2, -1.0f));
  REQUIRE(sr.response.status().code() == v2::OK);
  CHECK(sr.response.step().num_envs() == 1);
  CHECK(sr.blob.size() == MakeBlobLayout(SpecOf(make), 1, false).bytes);

  v2::Request stats = NewRequest();
  stats.mutable_stats();
  v2::Response st = Call(&service, stats);
  CHECK(st.stats().pools() == 1);
  CHECK(st.stats().envs() == 3);
  CHECK(st.stats().env_steps() == 1);
  CHECK(st.stats().agent_steps() == 6);

  v2::Request close = NewRequest();
  close.mutable_close()->set_pool_id(pool);
  CHECK(Call(&service, close).status().code() == v2::OK);
  CHECK(service.num_pools() == 0);
  CHECK(Call(&service, close).status().code() == v2::NOT_FOUND);
}

// The arrays of a blob of `envs` envs, each as bytes, in the layout's order.
std::vector<std::string> BlobArrays(const std::string& blob, const BlobLayout& layout) {
  REQUIRE(blob.size() == layout.bytes);
  std::vector<std::string> arrays;
  for (int k = 0; k < BlobLayout::kNumArrays; ++k) {
    arrays.push_back(blob.substr(layout.offset[k], layout.size[k]));
  }
  return arrays;
}

// The same arrays of a BatchResult.
std::vector<std::string> ResultArrays(const BatchResult& r) {
  const auto bytes = [](const auto& v) {
    return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(v[0]));
  };
  return {bytes(r.obs),    bytes(r.reward),  bytes(r.terminated), bytes(r.truncated),
          bytes(r.active), bytes(r.present), bytes(r.autoreset),  bytes(r.state)};
}

TEST_CASE("A batch's blob holds the pool's arrays at the layout's places, the gaps zero") {
  // The service's pool and one made here from the same config and seed, fed the same calls:
  // every array of every reply is the in-process pool's, byte for byte, through autoresets and
  // subsets, and every byte between the arrays is zero.
  const bool with_state = GENERATE(false, true);
  INFO("state " << with_state);
  Service service(ServiceOptions{});
  v2::Request make = MakeRequest("SA", 7, 3);  // 7 agents: flag arrays of odd lengths
  make.mutable_make()->set_with_state(with_state);
  (*make.mutable_make()->mutable_config()->mutable_params())["max_time_s"] = 12 * 10;
  const v2::Response made = Call(&service, make);
  REQUIRE(made.status().code() == v2::OK);
  EnvConfig config;
  REQUIRE(EnvConfigFromProto(make.make().config(), &config).ok());
  std::unique_ptr<Pool> local;
  REQUIRE(Pool::Create(config, 3, {}, 5, with_state, &local).ok());
  ThreadPool threads(1);
  BatchResult want;
  v2::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(made.make().pool_id());
  const Reply reset_reply = Send(&service, reset.SerializeAsString(), nullptr);
  REQUIRE(local->Reset({}, ResetSpec{}, &threads, &want).ok());
  const EnvSpec& spec = local->spec();
  CHECK(BlobArrays(reset_reply.blob, MakeBlobLayout(spec, 3, with_state)) == ResultArrays(want));
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> uniform(-1.0f, 1.0f);
  int episodes = 0;
  for (int k = 0; k < 60; ++k) {
    INFO("step " << k);
    const std::vector<uint32_t> ids =
        k % 5 == 2 ? std::vector<uint32_t>{2, 0} : std::vector<uint32_t>{};
    const size_t envs = ids.empty() ? 3 : ids.size();
    std::vector<float> actions(envs * spec.num_agents * spec.action_dim);
    for (float& a : actions) a = uniform(rng);
    v2::Request step = NewRequest(100 + k);
    step.mutable_step()->set_pool_id(made.make().pool_id());
    for (uint32_t id : ids) step.mutable_step()->add_env_ids(id);
    const Reply got = Step(&service, step, ActionsFrame(actions));
    REQUIRE(got.response.status().code() == v2::OK);
    CHECK(got.response.request_id() == 100 + static_cast<uint64_t>(k));
    REQUIRE(local->Step(ids, actions.data(), actions.size(), &threads, &want).ok());
    const BlobLayout layout = MakeBlobLayout(spec, envs, with_state);
    CHECK(BlobArrays(got.blob, layout) == ResultArrays(want));
    for (int a = 1; a < BlobLayout::kNumArrays; ++a) {
      for (size_t at = layout.offset[a - 1] + layout.size[a - 1]; at < layout.offset[a]; ++at) {
        CHECK(got.blob[at] == 0);
      }
    }
    const v2::Batch& batch = got.response.step();
    CHECK(batch.num_envs() == envs);
    REQUIRE(batch.episodes_size() == static_cast<int>(want.episodes.size()));
    for (int e = 0; e < batch.episodes_size(); ++e) {
      CHECK(batch.episodes(e).env_id() == want.episodes[e].env_id);
      CHECK(batch.episodes(e).intrusions() == want.episodes[e].metrics.intrusions);
      CHECK(batch.episodes(e).closed_by_autoreset() == want.episodes[e].closed_by_autoreset);
    }
    episodes += batch.episodes_size();
  }
  CHECK(episodes >= 6);  // episodes of 12 steps: ends and autoresets came through
}

TEST_CASE("A policy request returns the server-side policy's actions and changes nothing") {
  Service service(ServiceOptions{});
  v2::Request hello = NewRequest();
  hello.mutable_hello();
  const v2::Response hi = Call(&service, hello);
  REQUIRE(hi.hello().policies_size() == 2);
  CHECK(hi.hello().policies(0) == "mvp");
  CHECK(hi.hello().policies(1) == "geometric");
  CHECK(Advertises(&service, "policies"));
  const uint64_t pool = Call(&service, MakeRequest("SA", 6, 3)).make().pool_id();
  v2::Request policy = NewRequest();
  policy.mutable_policy()->set_pool_id(pool);
  policy.mutable_policy()->set_policy("mvp");
  const Reply refused = Send(&service, policy.SerializeAsString(), nullptr);
  CHECK(refused.response.status().code() == v2::FAILED_PRECONDITION);
  CHECK(refused.response.status().message() == "env 0 has not been reset");
  CHECK_FALSE(refused.has_blob);  // an error is one frame
  v2::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(pool);
  for (uint64_t seed : {4, 5, 6}) reset.mutable_reset()->add_seeds(seed);
  REQUIRE(Call(&service, reset).status().code() == v2::OK);
  policy.mutable_policy()->add_env_ids(2);
  policy.mutable_policy()->add_env_ids(0);
  const Reply got = Send(&service, policy.SerializeAsString(), nullptr);
  REQUIRE(got.response.status().code() == v2::OK);
  CHECK(got.response.policy().num_envs() == 2);
  CHECK(got.blob.size() == 2 * 6 * 2 * sizeof(float));
  policy.mutable_policy()->set_policy("bluesky");
  const v2::Response unknown = Call(&service, policy);
  CHECK(unknown.status().code() == v2::NOT_FOUND);
  CHECK(unknown.status().field() == "policy");
  CHECK(unknown.status().message() == "policy=bluesky: unknown policy; known: mvp, geometric");
  policy.mutable_policy()->set_policy("mvp");
  policy.mutable_policy()->set_pool_id(pool + 7);
  CHECK(Call(&service, policy).status().code() == v2::NOT_FOUND);
  // Nothing stepped: a step after it is the step after the reset.
  v2::Request step = NewRequest();
  step.mutable_step()->set_pool_id(pool);
  const std::string actions = ActionsFrame(3, 6, 2, -1.0f);
  const std::string after_policy = Step(&service, step, actions).blob;
  Call(&service, reset);
  CHECK(Step(&service, step, actions).blob == after_policy);
}

TEST_CASE("get_state and set_state move envs between pools, and refuse what does not fit") {
  Service service(ServiceOptions{});
  CHECK(Advertises(&service, "snapshots"));
  const uint64_t from = Call(&service, MakeRequest("SA", 6, 3)).make().pool_id();
  const uint64_t to = Call(&service, MakeRequest("SA", 6, 2)).make().pool_id();
  for (uint64_t pool : {from, to}) {
    v2::Request reset = NewRequest();
    reset.mutable_reset()->set_pool_id(pool);
    REQUIRE(Call(&service, reset).status().code() == v2::OK);
  }
  v2::Request step_from = NewRequest();
  step_from.mutable_step()->set_pool_id(from);
  const std::string turns = ActionsFrame(3, 6, 2, 0.5f);
  for (int k = 0; k < 3; ++k)
    REQUIRE(Step(&service, step_from, turns).response.status().code() == v2::OK);

  v2::Request get = NewRequest();
  get.mutable_get_state()->set_pool_id(from);
  get.mutable_get_state()->add_env_ids(2);
  get.mutable_get_state()->add_env_ids(0);
  const Reply got = Send(&service, get.SerializeAsString(), nullptr);
  REQUIRE(got.response.status().code() == v2::OK);
  CHECK_FALSE(got.has_blob);
  REQUIRE(got.response.get_state().states_size() == 2);

  v2::Request set = NewRequest();
  set.mutable_set_state()->set_pool_id(to);
  for (const std::string& state : got.response.get_state().states()) {
    set.mutable_set_state()->add_states(state);
  }
  SECTION("restored envs step as the ones they came from") {
    const Reply put = Send(&service, set.SerializeAsString(), nullptr);
    REQUIRE(put.response.status().code() == v2::OK);
    CHECK(put.response.set_state().num_envs() == 2);
    REQUIRE(put.has_blob);
    CHECK(put.blob.size() == MakeBlobLayout(SpecOf(MakeRequest("SA", 6, 2)), 2, false).bytes);
    v2::Request step_to = NewRequest();
    step_to.mutable_step()->set_pool_id(to);
    step_from.mutable_step()->add_env_ids(2);
    step_from.mutable_step()->add_env_ids(0);
    const std::string two = ActionsFrame(2, 6, 2, 0.25f);
    for (int k = 0; k < 5; ++k) {
      CHECK(Step(&service, step_to, two).blob == Step(&service, step_from, two).blob);
    }
  }
  SECTION("a wrong count, bytes of another config or damaged bytes change nothing") {
    v2::Request get_to = NewRequest();
    get_to.mutable_get_state()->set_pool_id(to);
    const std::string before = Call(&service, get_to).SerializeAsString();
    v2::Request one = set;
    one.mutable_set_state()->mutable_states()->RemoveLast();
    const v2::Response short_count = Call(&service, one);
    CHECK(short_count.status().code() == v2::INVALID_ARGUMENT);
    CHECK(short_count.status().field() == "states.size");
    const uint64_t other = Call(&service, MakeRequest("PA", 6, 1)).make().pool_id();
    v2::Request reset = NewRequest();
    reset.mutable_reset()->set_pool_id(other);
    REQUIRE(Call(&service, reset).status().code() == v2::OK);
    get.mutable_get_state()->set_pool_id(other);
    get.mutable_get_state()->clear_env_ids();
    *set.mutable_set_state()->mutable_states(1) = Call(&service, get).get_state().states(0);
    const v2::Response foreign = Call(&service, set);
    CHECK(foreign.status().code() == v2::INVALID_ARGUMENT);
    CHECK(foreign.status().field() == "states[1]");
    CHECK_THAT(foreign.status().message(), Catch::Contains("a snapshot of PA with 6 aircraft"));
    std::string damaged = got.response.get_state().states(0);
    damaged[damaged.size() / 2] ^= 1;
    *set.mutable_set_state()->mutable_states(1) = damaged;
    const v2::Response bad = Call(&service, set);
    CHECK(bad.status().field() == "states[1]");
    CHECK_THAT(bad.status().message(), Catch::Contains("damaged"));
    CHECK(Call(&service, get_to).SerializeAsString() == before);
  }
  SECTION("unknown pools and env ids are refused") {
    get.mutable_get_state()->set_pool_id(to + 10);
    CHECK(Call(&service, get).status().code() == v2::NOT_FOUND);
    get.mutable_get_state()->set_pool_id(from);
    get.mutable_get_state()->add_env_ids(3);
    const v2::Response no_env = Call(&service, get);
    CHECK(no_env.status().code() == v2::NOT_FOUND);
    CHECK(no_env.status().field() == "env_ids[2]");
  }
}

TEST_CASE("Over the unsent-reply cap, steps and resets are refused and change nothing") {
  ServiceOptions options;
  options.max_unsent_reply_bytes = 1000;
  Service service(options);
  Service twin(options);
  const uint64_t pool = Call(&service, MakeRequest("SA", 6, 2)).make().pool_id();
  REQUIRE(Call(&twin, MakeRequest("SA", 6, 2)).make().pool_id() == pool);
  v2::Request reset = NewRequest(2);
  reset.mutable_reset()->set_pool_id(pool);
  v2::Request step = NewRequest(3);
  step.mutable_step()->set_pool_id(pool);
  const std::string actions = ActionsFrame(2, 6, 2, 0.5f);
  REQUIRE(Call(&service, reset).status().code() == v2::OK);
  REQUIRE(Call(&twin, reset).status().code() == v2::OK);

  // The caller's count of what the client has not taken yet, as the socket loop passes it.
  const auto call = [&](const v2::Request& request, uint64_t unsent) {
    return Send(&service, request.SerializeAsString(), request.has_step() ? &actions : nullptr,
                "client-a", 0, unsent);
  };
  for (const v2::Request* request : {&step, &reset}) {
    const Reply refused = call(*request, 1001);
    CHECK(refused.response.status().code() == v2::RESOURCE_EXHAUSTED);
    CHECK(refused.response.request_id() == request->request_id());
    CHECK_FALSE(refused.has_blob);
    CHECK_THAT(refused.response.status().message(),
               Catch::Contains("1001 bytes") && Catch::Contains("cap of 1000") &&
                   Catch::Contains("--max-unsent-reply-bytes"));
  }
  // Small replies still go: the client can ask what is wrong and close its pools.
  v2::Request stats = NewRequest(4);
  stats.mutable_stats();
  CHECK(call(stats, 1 << 30).response.status().code() == v2::OK);
  CHECK(call(NewRequest(5), 1 << 30).response.status().code() == v2::PROTOCOL);  // no body
  v2::Request hello = NewRequest(6);
  hello.mutable_hello();
  CHECK(call(hello, 1 << 30).response.status().code() == v2::OK);
  // At the cap exactly it is not over it; the step is the twin's first too.
  const Reply stepped = call(step, 1000);
  REQUIRE(stepped.response.status().code() == v2::OK);
  CHECK(stepped.blob == Step(&twin, step, actions).blob);
}

TEST_CASE("Stats say how long requests took to handle and replies to send") {
  Service service(ServiceOptions{});
  v2::Request stats = NewRequest();
  stats.mutable_stats();
  const auto seconds_since = [](std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  const auto t0 = std::chrono::steady_clock::now();
  const v2::StatsResponse first = Call(&service, stats).stats();
  CHECK(first.handle_s() == 0);  // up to the start of the stats request itself
  CHECK(first.send_s() == 0);
  const v2::Response made = Call(&service, MakeRequest("SA", 10, 4));
  REQUIRE(made.status().code() == v2::OK);
  const uint64_t pool = made.make().pool_id();
  v2::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(pool);
  REQUIRE(Call(&service, reset).status().code() == v2::OK);
  v2::Request step = NewRequest();
  step.mutable_step()->set_pool_id(pool);
  const std::string actions = ActionsFrame(4, 10, 2, 0.0f);
  for (int k = 0; k < 20; ++k) {
    REQUIRE(Step(&service, step, actions).response.status().code() == v2::OK);
  }
  v2::Request bad = NewRequest();
  bad.mutable_step()->set_pool_id(pool + 100);
  CHECK(Step(&service, bad, actions).response.status().code() == v2::NOT_FOUND);
  const v2::StatsResponse second = Call(&service, stats).stats();
  const double wall = seconds_since(t0);
  CHECK(second.handle_s() > 0);
  CHECK(second.handle_s() <= wall);  // the handler's own clock, inside this test's
  CHECK(second.send_s() == 0);       // only a server's socket loop sends
  service.AddSendSeconds(0.25);
  service.AddSendSeconds(0.5);
  const v2::StatsResponse third = Call(&service, stats).stats();
  CHECK(third.send_s() == 0.75);
  CHECK(third.handle_s() > second.handle_s());  // the stats request before it counts too
}

// Maps a pool's shared memory by name, as a client on the same machine does; null on failure.
const char* MapShared(const v2::SharedMemory& shared) {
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

TEST_CASE("A shared-memory pool writes the blob into the slot a request names") {
  const int envs = GENERATE(3, 16);
  const int aircraft = envs == 3 ? 7 : 20;
  Service service(ServiceOptions{});
  v2::Request shared_make = MakeRequest("PA", aircraft, envs);
  shared_make.mutable_make()->set_shared_memory_slots(3);
  shared_make.mutable_make()->set_with_state(true);
  v2::Request socket_make = MakeRequest("PA", aircraft, envs);
  socket_make.mutable_make()->set_with_state(true);
  const v2::MakeResponse made = Call(&service, shared_make).make();
  const uint64_t pool = made.pool_id();
  const uint64_t reference = Call(&service, socket_make).make().pool_id();
  const v2::SharedMemory& shared = made.shared_memory();
  CHECK(shared.slots() == 3);
  CHECK(shared.slot_bytes() % 64 == 0);
  CHECK(shared.slot_bytes() >= MakeBlobLayout(SpecOf(shared_make), envs, true).bytes);
  CHECK(shared.name().rfind("/atcsim-", 0) == 0);
  const char* slots = MapShared(shared);
  REQUIRE(slots != nullptr);
  const std::string actions = ActionsFrame(envs, aircraft, 1, 0.5f);

  // Each request goes to the shared pool (with a slot or without) and to the reference pool;
  // the shared one's blob must be the reference's, byte for byte.
  const auto both = [&](bool reset, int slot) {
    v2::Request r = NewRequest(7);
    if (reset) r.mutable_reset();
    const auto set_pool = [&](uint64_t id) {
      reset ? r.mutable_reset()->set_pool_id(id) : r.mutable_step()->set_pool_id(id);
    };
    set_pool(reference);
    const Reply want = Send(&service, r.SerializeAsString(), reset ? nullptr : &actions);
    REQUIRE(want.response.status().code() == v2::OK);
    REQUIRE(want.has_blob);
    set_pool(pool);
    if (slot >= 0) r.set_reply_slot(slot);
    const Reply got = Send(&service, r.SerializeAsString(), reset ? nullptr : &actions);
    REQUIRE(got.response.status().code() == v2::OK);
    const v2::Batch& g = reset ? got.response.reset() : got.response.step();
    const v2::Batch& w = reset ? want.response.reset() : want.response.step();
    CHECK(g.num_envs() == static_cast<uint32_t>(envs));
    CHECK(g.episodes_size() == w.episodes_size());
    if (slot < 0) {  // no slot: the blob is the second frame
      CHECK_FALSE(g.has_shared_slot());
      CHECK(got.blob == want.blob);
      return;
    }
    REQUIRE(g.has_shared_slot());
    CHECK(g.shared_slot() == static_cast<uint32_t>(slot));
    CHECK_FALSE(got.has_blob);  // nothing goes on the socket but the header
    REQUIRE(want.blob.size() <= shared.slot_bytes());
    CHECK(std::memcmp(slots + slot * shared.slot_bytes(), want.blob.data(), want.blob.size()) == 0);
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
    v2::Request r = NewRequest(8);
    r.mutable_step()->set_pool_id(pool);
    const std::string slot0(slots, shared.slot_bytes());
    for (uint32_t bad : {3u, 64u, 4000000000u}) {
      r.set_reply_slot(bad);
      const v2::Response refused = Step(&service, r, actions).response;
      CHECK(refused.status().code() == v2::INVALID_ARGUMENT);
      CHECK_THAT(refused.status().message(), Catch::Contains("reply_slot=" + std::to_string(bad)));
      CHECK_THAT(refused.status().message(), Catch::Contains("3 slots"));
    }
    CHECK(std::string(slots, shared.slot_bytes()) == slot0);
    both(/*reset=*/false, 0);  // still in step with the reference pool
  }
  SECTION("a slot for a pool without shared memory, or on another request, is refused") {
    v2::Request r = NewRequest(9);
    r.mutable_step()->set_pool_id(reference);
    r.set_reply_slot(0);
    const v2::Response refused = Step(&service, r, actions).response;
    CHECK(refused.status().code() == v2::INVALID_ARGUMENT);
    CHECK_THAT(refused.status().message(), Catch::Contains("without shared_memory_slots"));
    v2::Request close = NewRequest(10);
    close.mutable_close()->set_pool_id(pool);
    close.set_reply_slot(0);
    const v2::Response not_closed = Call(&service, close);
    CHECK(not_closed.status().code() == v2::INVALID_ARGUMENT);
    CHECK_THAT(not_closed.status().message(),
               Catch::Contains("reset, step and set_state requests only"));
    CHECK(service.num_pools() == 2);
    both(/*reset=*/false, 1);  // neither pool moved
  }
  munmap(const_cast<char*>(slots), shared.slots() * shared.slot_bytes());
}

TEST_CASE("Shared memory over the slot or byte caps is refused and makes no pool") {
  ServiceOptions options;
  v2::Request make = MakeRequest("SA", 20, 64);
  make.mutable_make()->set_shared_memory_slots(4);
  {
    Service probe(options);
    const v2::MakeResponse made = Call(&probe, make).make();
    options.max_shared_memory_bytes = 4 * made.shared_memory().slot_bytes();  // room for one
    CHECK(made.shared_memory().slot_bytes() >= 64 * 20 * (36 + 1) * 4);
  }
  Service service(options);
  SECTION("more than kMaxSharedMemorySlots") {
    make.mutable_make()->set_shared_memory_slots(kMaxSharedMemorySlots + 1);
    const v2::Response refused = Call(&service, make);
    CHECK(refused.status().code() == v2::INVALID_ARGUMENT);
    CHECK_THAT(refused.status().message(), Catch::Contains("make.shared_memory_slots=65"));
    CHECK(refused.status().field() == "make.shared_memory_slots");
    CHECK(service.num_pools() == 0);
  }
  SECTION("past the bytes cap, until a pool that holds shared memory closes") {
    const v2::Response first = Call(&service, make);
    REQUIRE(first.status().code() == v2::OK);
    const v2::Response second = Call(&service, make);
    CHECK(second.status().code() == v2::RESOURCE_EXHAUSTED);
    CHECK_THAT(second.status().message(), Catch::Contains("--max-shared-memory-bytes"));
    // What a client that asked for slots by default retries without them on.
    CHECK(second.status().field() == "make.shared_memory_slots");
    CHECK(service.num_pools() == 1);
    CHECK(NameExists(first.make().shared_memory().name()));
    v2::Request close = NewRequest();
    close.mutable_close()->set_pool_id(first.make().pool_id());
    REQUIRE(Call(&service, close).status().code() == v2::OK);
    CHECK_FALSE(NameExists(first.make().shared_memory().name()));  // closing unlinks it
    CHECK(Call(&service, make).status().code() == v2::OK);
  }
}

TEST_CASE("A steady stream of steps allocates nothing") {
  // The request and its response live in an arena whose first block is kept, and the reply's
  // blob is malloc's, handed to ZeroMQ whole (not counted here: operator new is).
  const bool shared = GENERATE(false, true);
  Service service(ServiceOptions{});
  v2::Request make = MakeRequest("SA", 20, 16);
  if (shared) make.mutable_make()->set_shared_memory_slots(1);
  const v2::Response made = Call(&service, make);
  REQUIRE(made.status().code() == v2::OK);
  v2::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(made.make().pool_id());
  REQUIRE(Call(&service, reset).status().code() == v2::OK);
  v2::Request step = NewRequest();
  step.mutable_step()->set_pool_id(made.make().pool_id());
  if (shared) step.set_reply_slot(0);
  const std::string header = step.SerializeAsString();
  const std::string actions =
      ActionsFrame(16, made.make().spec().num_agents(), made.make().spec().action_dim(), 0.0f);
  const FrameBytes head{header.data(), header.size()}, payload{actions.data(), actions.size()};
  int counted = 0;
  for (int k = 0; k < 40; ++k) {
    g_allocations = 0;
    g_count_allocations = k >= 5;  // the first steps grow the kept buffers
    const std::string& reply = service.Handle("client-a", head, &payload, 0);
    g_count_allocations = false;
    size_t bytes = 0;
    FreeReplyBlob(service.TakeReplyBlob(&bytes));
    v2::Response response;
    REQUIRE(response.ParseFromString(reply));
    REQUIRE(response.status().code() == v2::OK);
    // A finished episode's metrics and an autoreset's scenario do allocate; every such step
    // carries episode metrics (an autoreset those of the episode it closes).
    if (k < 5 || response.step().episodes_size() > 0) continue;
    INFO("step " << k << ", shared " << shared);
    CHECK(g_allocations == 0);
    ++counted;
  }
  CHECK(counted >= 20);
}

TEST_CASE("A step needs its actions frame, and nothing else takes a second frame") {
  Service service(ServiceOptions{});
  const uint64_t pool = Call(&service, MakeRequest("SA", 5, 2)).make().pool_id();
  v2::Request reset = NewRequest(3);
  reset.mutable_reset()->set_pool_id(pool);
  REQUIRE(Call(&service, reset).status().code() == v2::OK);
  v2::Request step = NewRequest(4);
  step.mutable_step()->set_pool_id(pool);
  const Reply alone = Send(&service, step.SerializeAsString(), nullptr);
  CHECK(alone.response.request_id() == 4);
  CHECK(alone.response.status().code() == v2::PROTOCOL);
  CHECK(alone.response.status().field() == "actions");
  CHECK_THAT(alone.response.status().message(), Catch::Contains("second frame"));
  CHECK_FALSE(alone.has_blob);
  const std::string extra = ActionsFrame(2, 5, 2, 0.0f);
  const Reply reset_with = Send(&service, reset.SerializeAsString(), &extra);
  CHECK(reset_with.response.status().code() == v2::PROTOCOL);
  CHECK(reset_with.response.status().message() == "a reset request is one frame; it had a second");
  // Neither moved the pool: its first step is still the first after the reset.
  Service twin(ServiceOptions{});
  REQUIRE(Call(&twin, MakeRequest("SA", 5, 2)).make().pool_id() == pool);
  REQUIRE(Call(&twin, reset).status().code() == v2::OK);
  CHECK(Step(&service, step, extra).blob == Step(&twin, step, extra).blob);
}

TEST_CASE("Bad requests get an error naming the problem and change nothing") {
  ServiceOptions options;
  options.max_envs_per_pool = 8;
  options.max_aircraft = 30;
  options.max_request_bytes = 4096;
  Service service(options);
  v2::Response made = Call(&service, MakeRequest("SA", 5, 2));
  const uint64_t pool = made.make().pool_id();
  v2::Request reset = NewRequest();
  reset.mutable_reset()->set_pool_id(pool);
  REQUIRE(Call(&service, reset).status().code() == v2::OK);
  v2::Request step = NewRequest();
  step.mutable_step()->set_pool_id(pool);

  SECTION("garbage bytes") {
    const Reply resp = Send(&service, "\xff\xff\xff\xff garbage", nullptr);
    CHECK(resp.response.status().code() == v2::PROTOCOL);
    CHECK_FALSE(resp.has_blob);
  }
  SECTION("wrong protocol version") {
    v2::Request r = NewRequest();
    r.set_protocol_version(1);
    r.mutable_hello();
    v2::Response resp = Call(&service, r);
    CHECK(resp.status().code() == v2::PROTOCOL);
    CHECK_THAT(resp.status().message(), Catch::Contains("protocol_version=1"));
    CHECK_THAT(resp.status().message(), Catch::Contains("speaks version 2"));
    CHECK(resp.status().field() == "protocol_version");
  }
  SECTION("no body") {
    const v2::Response resp = Call(&service, NewRequest());
    CHECK(resp.status().code() == v2::PROTOCOL);
    CHECK(resp.status().field().empty());  // about no one field
  }
  SECTION("unknown pool and another client's pool") {
    v2::Request r = NewRequest();
    r.mutable_reset()->set_pool_id(999);
    CHECK(Call(&service, r).status().code() == v2::NOT_FOUND);
    CHECK(Call(&service, reset, "client-b").status().code() == v2::NOT_FOUND);
  }
  SECTION("unknown, repeated or too many env ids") {
    v2::Request r = step;
    r.mutable_step()->add_env_ids(5);
    v2::Response resp = Step(&service, r, ActionsFrame(1, 5, 2, 0.0f)).response;
    CHECK(resp.status().code() == v2::NOT_FOUND);
    CHECK_THAT(resp.status().message(), Catch::Contains("env_ids[0]=5"));
    v2::Request ids = reset;
    for (int k = 0; k < 1000; ++k) ids.mutable_reset()->add_env_ids(k % 2);
    resp = Call(&service, ids);
    CHECK(resp.status().field() == "env_ids[2]");
    CHECK_THAT(resp.status().message(), Catch::Contains("appears twice"));
  }
  SECTION("actions of the wrong size, NaN, out of bounds") {
    const v2::Response size = Step(&service, step, ActionsFrame(2, 5, 1, 0.0f)).response;
    CHECK(size.status().code() == v2::INVALID_ARGUMENT);
    CHECK(size.status().field() == "actions");
    CHECK_THAT(size.status().message(), Catch::Contains("actions=40 bytes: must be 2 envs x 5 "
                                                        "agents x 2 x 4 bytes (float32) = 80"));
    CHECK_THAT(Step(&service, step, ActionsFrame(2, 5, 2, NAN)).response.status().message(),
               Catch::Contains("nan"));
    CHECK_THAT(Step(&service, step, ActionsFrame(2, 5, 2, 2.0f)).response.status().message(),
               Catch::Contains("within [-1, 1]"));
  }
  SECTION("over the caps") {
    const v2::Response envs = Call(&service, MakeRequest("SA", 5, 9));
    CHECK(envs.status().code() == v2::RESOURCE_EXHAUSTED);
    CHECK(envs.status().field() == "make.num_envs");
    const v2::Response aircraft = Call(&service, MakeRequest("SA", 31, 1));
    CHECK(aircraft.status().code() == v2::RESOURCE_EXHAUSTED);
    CHECK(aircraft.status().field() == "scenario.num_aircraft");
    CHECK(Send(&service, std::string(5000, 'x'), nullptr).response.status().code() ==
          v2::RESOURCE_EXHAUSTED);
    // Both frames count: a small header with a big actions frame is over the limit too.
    const std::string big(4090, 'x');
    CHECK(Send(&service, step.SerializeAsString(), &big).response.status().code() ==
          v2::RESOURCE_EXHAUSTED);
  }
  SECTION("invalid configs") {
    v2::Request r = MakeRequest("SA", 1, 1);
    const v2::Response config = Call(&service, r);
    CHECK_THAT(config.status().message(), Catch::Contains("scenario.num_aircraft=1"));
    CHECK(config.status().field() == "scenario.num_aircraft");  // InvalidField names it
    r = MakeRequest("ZZ", 5, 1);
    CHECK(Call(&service, r).status().code() == v2::NOT_FOUND);
  }
  // Nothing moved: the pool's envs are still at step 0, and a good request works.
  CHECK(service.num_pools() == 1);
  CHECK(Step(&service, step, ActionsFrame(2, 5, 2, -1.0f)).response.status().code() == v2::OK);
}

// A request's two frames; `payload` empty and `has_payload` false for a one-frame request.
struct Frames {
  std::string header, payload;
  bool has_payload = false;
};

// Valid requests on `pool` that mutations start from: every kind, with maps, repeated fields,
// actions and strings to corrupt.
std::vector<Frames> SeedRequests(uint64_t pool) {
  std::vector<Frames> out;
  const auto add = [&out](const v2::Request& r, const std::string* payload = nullptr) {
    out.push_back({r.SerializeAsString(), payload ? *payload : "", payload != nullptr});
  };
  v2::Request r = NewRequest();
  r.mutable_hello();
  add(r);
  r = MakeRequest("SA", 5, 2);
  (*r.mutable_make()->mutable_config()->mutable_params())["reward.priority"] = -0.1;
  add(r);
  r = NewRequest();
  r.mutable_reset()->set_pool_id(pool);
  r.mutable_reset()->add_seeds(11);
  r.mutable_reset()->add_seeds(12);
  add(r);
  r = NewRequest();
  r.mutable_reset()->set_pool_id(pool);
  r.mutable_reset()->set_scenario_set("test");
  r.mutable_reset()->add_env_ids(1);
  r.mutable_reset()->add_scenario_indices(3);
  add(r);
  for (float value : {-1.0f, 0.25f, 1.0f}) {
    r = NewRequest();
    r.mutable_step()->set_pool_id(pool);
    const std::string actions = ActionsFrame(2, 5, 2, value);
    add(r, &actions);
  }
  r = NewRequest();
  r.mutable_step()->set_pool_id(pool);
  r.mutable_step()->add_env_ids(1);
  const std::string one = ActionsFrame(1, 5, 2, 0.5f);
  add(r, &one);
  r = NewRequest();
  r.mutable_policy()->set_pool_id(pool);
  r.mutable_policy()->set_policy("mvp");
  r.mutable_policy()->add_env_ids(1);
  add(r);
  return out;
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
std::string Canonical(const v2::Response& response) {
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
  const auto send = [](Service* to, const Frames& f) {
    return Send(to, f.header, f.has_payload ? &f.payload : nullptr);
  };
  // A request that both must answer alike.
  auto both = [&](const Frames& request) {
    const Reply reply = send(&service, request);
    const Reply other = send(&twin, request);
    REQUIRE(Canonical(other.response) == Canonical(reply.response));
    REQUIRE(other.blob == reply.blob);
    return reply.response;
  };
  auto fresh_pool = [&] {
    const v2::Response made = both({MakeRequest("SA", 5, 2).SerializeAsString(), "", false});
    REQUIRE(made.status().code() == v2::OK);
    v2::Request reset = NewRequest();
    reset.mutable_reset()->set_pool_id(made.make().pool_id());
    REQUIRE(both({reset.SerializeAsString(), "", false}).status().code() == v2::OK);
    return made.make().pool_id();
  };
  uint64_t pool = fresh_pool();
  std::vector<Frames> seeds = SeedRequests(pool);
  std::mt19937_64 rng(20261216);
  int refused = 0, accepted = 0, pools_lost = 0;
  // protobuf logs every string field of invalid UTF-8 it parses; here that is hundreds of lines.
  const google::protobuf::LogSilencer quiet;
  for (int k = 0; k < 10000; ++k) {
    Frames request = seeds[rng() % seeds.size()];
    switch (rng() % 8) {
      case 0:  // the actions frame mutated instead, or one frame added or dropped
        if (request.has_payload) request.payload = Mutate(request.payload, &rng);
        break;
      case 1:
        request.has_payload = !request.has_payload;
        break;
      default:
        request.header = Mutate(request.header, &rng);
    }
    const Reply reply = send(&service, request);
    if (reply.response.status().code() != v2::OK) {
      ++refused;
      CHECK_FALSE(reply.response.status().message().empty());
      CHECK_FALSE(reply.has_blob);
    } else {
      ++accepted;
      const Reply twin_reply = send(&twin, request);
      // Stats count requests and time them, which differ by design.
      if (reply.response.body_case() != v2::Response::kStats) {
        REQUIRE(Canonical(twin_reply.response) == Canonical(reply.response));
        REQUIRE(twin_reply.blob == reply.blob);
      }
    }
    if (k % 50 == 49) {
      // The probe: one good step of the same pool on both, answered bit for bit alike.
      v2::Request step = NewRequest();
      step.mutable_step()->set_pool_id(pool);
      const v2::Response probe =
          both({step.SerializeAsString(), ActionsFrame(2, 5, 2, 0.75f), true});
      if (probe.status().code() != v2::OK) {  // an accepted mutation closed it
        REQUIRE(probe.status().code() == v2::NOT_FOUND);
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

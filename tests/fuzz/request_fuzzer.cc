// Fuzzes the request decoder and everything behind it: the bytes a client sends, as requests of
// one client to a fresh service. The input is a sequence of records, each a little-endian
// uint16 length and that many bytes of a request's first frame, then a uint16 length and the
// second frame (0xFFFF: the request has none); a truncated record ends the sequence. Every
// reply must be a Response with a status, and the service must answer a hello afterwards.
// ATCSIM_FUZZ_VERBOSE=1 prints each reply's status, to see what an input does.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "atcsim/v2/atcsim.pb.h"
#include "server/service/service.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

// Caps small enough that no input makes a slow or large batch.
atcsim::ServiceOptions FuzzOptions() {
  atcsim::ServiceOptions options;
  options.threads = 1;
  options.max_envs_per_pool = 8;
  options.max_total_envs = 32;
  options.max_aircraft = 40;
  options.max_total_aircraft = 32 * 40;
  options.max_pools_per_client = 4;
  options.max_request_bytes = 1 << 16;
  options.max_shared_memory_bytes = 0;  // no shared memory objects left behind
  return options;
}

bool ReadU16(const uint8_t*& data, const uint8_t* end, uint16_t* out) {
  if (end - data < 2) return false;
  *out = static_cast<uint16_t>(data[0] | (data[1] << 8));
  data += 2;
  return true;
}

// Handles one request and checks its reply.
void HandleAndCheck(atcsim::Service& service, const atcsim::FrameBytes& header,
                    const atcsim::FrameBytes* payload, double now_s) {
  const std::string& reply = service.Handle("fuzz-client", header, payload, now_s);
  atcsim::v2::Response response;
  FUZZ_CHECK(response.ParseFromString(reply));
  FUZZ_CHECK(response.has_status());
  static const bool verbose = std::getenv("ATCSIM_FUZZ_VERBOSE") != nullptr;
  if (verbose) {
    std::fprintf(stderr, "request %zu bytes -> %s %s\n", header.size,
                 atcsim::v2::StatusCode_Name(response.status().code()).c_str(),
                 response.status().message().c_str());
  }
  size_t blob_bytes = 0;
  if (void* blob = service.TakeReplyBlob(&blob_bytes)) atcsim::FreeReplyBlob(blob);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  QuietLogs();
  atcsim::Service service(FuzzOptions());
  const uint8_t* end = data + size;
  double now_s = 0;
  uint16_t header_bytes, payload_bytes;
  while (ReadU16(data, end, &header_bytes) && end - data >= header_bytes) {
    const atcsim::FrameBytes header{data, header_bytes};
    data += header_bytes;
    if (!ReadU16(data, end, &payload_bytes)) payload_bytes = 0xFFFF;
    atcsim::FrameBytes payload{data, 0};
    const bool has_payload = payload_bytes != 0xFFFF && end - data >= payload_bytes;
    if (has_payload) {
      payload.size = payload_bytes;
      data += payload_bytes;
    }
    HandleAndCheck(service, header, has_payload ? &payload : nullptr, now_s);
    now_s += 1;
  }
  // Whatever came before, the service still answers.
  atcsim::v2::Request hello;
  hello.set_protocol_version(2);
  hello.set_request_id(7);
  hello.mutable_hello()->set_client_name("fuzz");
  const std::string bytes = hello.SerializeAsString();
  const atcsim::FrameBytes header{bytes.data(), bytes.size()};
  const std::string& reply = service.Handle("fuzz-client", header, nullptr, now_s);
  atcsim::v2::Response response;
  FUZZ_CHECK(response.ParseFromString(reply));
  FUZZ_CHECK(response.request_id() == 7 && response.status().code() == 0);
  return 0;
}

#include "server/service/shared_memory.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cerrno>
#include <cstring>
#include <memory>

namespace atcsim {
namespace {

// Maps an object by name as a client would; null if shm_open fails (errno says why).
char* MapByName(const std::string& name, size_t bytes) {
  const int fd = shm_open(name.c_str(), O_RDWR, 0);
  if (fd < 0) return nullptr;
  void* data = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  close(fd);
  return data == MAP_FAILED ? nullptr : static_cast<char*>(data);
}

TEST_CASE("Shared memory is created zeroed under a fresh private name") {
  std::unique_ptr<SharedMemory> a, b;
  REQUIRE(SharedMemory::Create("/atcsim-test", 10000, &a).ok());
  REQUIRE(SharedMemory::Create("/atcsim-test", 10000, &b).ok());
  CHECK(a->name().rfind("/atcsim-test-", 0) == 0);
  CHECK(a->name() != b->name());
  CHECK(a->size() == 10000);
  CHECK(a->linked());
  for (size_t i = 0; i < a->size(); ++i) REQUIRE(a->data()[i] == 0);
  const std::string path = "/dev/shm" + a->name();
  struct stat st;
  REQUIRE(stat(path.c_str(), &st) == 0);
  CHECK((st.st_mode & 0777) == 0600);  // this user's only
  CHECK(st.st_size == 10000);
}

TEST_CASE("A client's mapping sees the server's writes, before and after the name goes") {
  std::unique_ptr<SharedMemory> shared;
  REQUIRE(SharedMemory::Create("/atcsim-test", 4096, &shared).ok());
  char* client = MapByName(shared->name(), 4096);
  REQUIRE(client != nullptr);
  std::memcpy(shared->data() + 100, "blob", 4);
  CHECK(std::memcmp(client + 100, "blob", 4) == 0);

  SECTION("Unlink removes the name and keeps both mappings") {
    shared->Unlink();
    CHECK_FALSE(shared->linked());
    errno = 0;
    CHECK(MapByName(shared->name(), 4096) == nullptr);
    CHECK(errno == ENOENT);
    std::memcpy(shared->data() + 200, "more", 4);
    CHECK(std::memcmp(client + 200, "more", 4) == 0);
    shared->Unlink();  // idempotent
    CHECK_FALSE(shared->linked());
  }
  SECTION("the destructor removes the name") {
    const std::string name = shared->name();
    shared.reset();
    CHECK(MapByName(name, 4096) == nullptr);
    CHECK(std::memcmp(client + 100, "blob", 4) == 0);  // a client's mapping outlives it
  }
  munmap(client, 4096);
}

TEST_CASE("Shared memory that cannot be made is an error naming why, and leaves nothing") {
  std::unique_ptr<SharedMemory> shared;
  SECTION("no bytes") {
    const Status s = SharedMemory::Create("/atcsim-test", 0, &shared);
    CHECK(s.code() == StatusCode::kInvalidArgument);
  }
  SECTION("a name shm_open refuses") {
    const Status s = SharedMemory::Create("/atcsim/test", 4096, &shared);
    CHECK(s.code() == StatusCode::kUnavailable);
    CHECK(s.message().find("/atcsim/test-") != std::string::npos);
  }
  SECTION("more than /dev/shm holds") {
    const Status s = SharedMemory::Create("/atcsim-test", size_t{1} << 50, &shared);
    CHECK(s.code() == StatusCode::kResourceExhausted);
    CHECK(s.message().find("/dev/shm") != std::string::npos);
  }
  CHECK(shared == nullptr);
}

}  // namespace
}  // namespace atcsim

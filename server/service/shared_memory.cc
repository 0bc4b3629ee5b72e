#include "server/service/shared_memory.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <random>

namespace atcsim {

namespace {

std::string ErrnoText(int error) { return std::strerror(error); }

// A name no other object has: the prefix, this process and 64 random bits (not a seeded stream:
// it names memory, it never reaches a result).
std::string FreshName(const std::string& prefix) {
  std::random_device device;
  const unsigned long long bits =
      (static_cast<unsigned long long>(device()) << 32) ^ static_cast<unsigned long long>(device());
  char suffix[64];
  std::snprintf(suffix, sizeof(suffix), "-%ld-%016llx", static_cast<long>(getpid()), bits);
  return prefix + suffix;
}

}  // namespace

Status SharedMemory::Create(const std::string& prefix, size_t bytes,
                            std::unique_ptr<SharedMemory>* out) {
  if (bytes == 0) return Status(StatusCode::kInvalidArgument, "shared memory of 0 bytes");
  std::string name;
  int fd = -1;
  for (int attempt = 0; attempt < 8 && fd < 0; ++attempt) {
    name = FreshName(prefix);
    fd = shm_open(name.c_str(), O_RDWR | O_CREAT | O_EXCL, 0600);
    if (fd < 0 && errno != EEXIST) break;
  }
  if (fd < 0) {
    return Status(StatusCode::kUnavailable,
                  "cannot create shared memory " + name + ": " + ErrnoText(errno));
  }
  // posix_fallocate, not ftruncate: it reserves the pages now, so a /dev/shm too small for the
  // object fails here rather than killing the server with SIGBUS when a reply is written.
  const int error = posix_fallocate(fd, 0, static_cast<off_t>(bytes));
  if (error != 0) {
    close(fd);
    shm_unlink(name.c_str());
    return Status(error == ENOSPC ? StatusCode::kResourceExhausted : StatusCode::kUnavailable,
                  "cannot reserve " + std::to_string(bytes) + " bytes of shared memory for " +
                      name + ": " + ErrnoText(error) +
                      (error == ENOSPC ? " (/dev/shm is full or too small)" : ""));
  }
  void* data = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_POPULATE, fd, 0);
  const int map_error = errno;
  close(fd);  // the mapping keeps the object
  if (data == MAP_FAILED) {
    shm_unlink(name.c_str());
    return Status(StatusCode::kUnavailable,
                  "cannot map shared memory " + name + ": " + ErrnoText(map_error));
  }
  out->reset(new SharedMemory(std::move(name), static_cast<char*>(data), bytes));
  return Status::Ok();
}

SharedMemory::~SharedMemory() {
  munmap(data_, size_);
  Unlink();
}

void SharedMemory::Unlink() {
  if (!linked_) return;
  shm_unlink(name_.c_str());
  linked_ = false;
}

}  // namespace atcsim

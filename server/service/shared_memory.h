// A POSIX shared-memory object that the server creates and a client on the same machine maps:
// a pool's reply slots (MakeRequest.shared_memory_slots), where a large batch is written once
// instead of copied through two sockets' kernel buffers.
#ifndef ATCSIM_SERVER_SERVICE_SHARED_MEMORY_H_
#define ATCSIM_SERVER_SERVICE_SHARED_MEMORY_H_

#include <cstddef>
#include <memory>
#include <string>

#include "server/core/status.h"

namespace atcsim {

// Owns the mapping and, until Unlink, the name; the destructor unmaps and unlinks.
class SharedMemory {
 public:
  // Creates an object of `bytes` bytes (> 0) under a fresh name starting with `prefix` (which
  // starts with '/', as shm_open wants), readable and writable by this user only, with its
  // pages reserved: a full /dev/shm is an error here (RESOURCE_EXHAUSTED), not a SIGBUS at the
  // first write. The bytes start zeroed.
  static Status Create(const std::string& prefix, size_t bytes, std::unique_ptr<SharedMemory>* out);

  SharedMemory(const SharedMemory&) = delete;
  SharedMemory& operator=(const SharedMemory&) = delete;
  ~SharedMemory();

  // The name to shm_open, kept after Unlink (for messages).
  const std::string& name() const { return name_; }
  // The mapped bytes.
  char* data() { return data_; }
  // Their number.
  size_t size() const { return size_; }
  // Whether the name still exists.
  bool linked() const { return linked_; }
  // Removes the name, so that nothing is left behind if the server dies; mappings (the
  // server's, a client's) stay valid. Idempotent.
  void Unlink();

 private:
  SharedMemory(std::string name, char* data, size_t size)
      : name_(std::move(name)), data_(data), size_(size) {}

  std::string name_;
  char* data_;
  size_t size_;
  bool linked_ = true;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_SERVICE_SHARED_MEMORY_H_

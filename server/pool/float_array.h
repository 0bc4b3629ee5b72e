// A float array in one heap block that another owner can take over whole. The pool writes a
// batch's observations into one; a zero-copy send then takes the block (with the batch's other
// outputs written behind the floats) instead of copying 190 KB per 64-env reply. For a reply in
// shared memory the array borrows the reply slot instead, and the pool writes there.
#ifndef ATCSIM_SERVER_POOL_FLOAT_ARRAY_H_
#define ATCSIM_SERVER_POOL_FLOAT_ARRAY_H_

#include <cstddef>
#include <cstdlib>
#include <new>
#include <vector>

namespace atcsim {

// Allocates a block of `bytes` bytes (16-byte aligned, as malloc returns it; throws
// std::bad_alloc): what FloatArray holds, and what a caller that sends blocks alongside the
// ones Release hands over allocates so that one free function serves all.
inline void* AllocateFloatBlock(size_t bytes) {
  void* block = std::malloc(bytes);
  if (block == nullptr) throw std::bad_alloc();
  return block;
}

// Frees a block of AllocateFloatBlock's, such as one FloatArray::Release handed over.
inline void FreeFloatBlock(void* block) { std::free(block); }

// Owns `size()` floats at the start of a block of `capacity_bytes()` bytes (16-byte aligned, as
// malloc returns it). Unlike std::vector, a new block's values are not zeroed: whoever resizes
// it writes every element, and Release hands the block over without copying it.
class FloatArray {
 public:
  FloatArray() = default;
  FloatArray(const FloatArray&) = delete;
  FloatArray& operator=(const FloatArray&) = delete;
  // Moves the block; `other` is left empty.
  FloatArray(FloatArray&& other) noexcept
      : data_(other.data_),
        size_(other.size_),
        capacity_bytes_(other.capacity_bytes_),
        own_(other.own_),
        own_bytes_(other.own_bytes_),
        borrowing_(other.borrowing_) {
    other.data_ = other.own_ = nullptr;
    other.size_ = other.capacity_bytes_ = other.own_bytes_ = 0;
    other.borrowing_ = false;
  }
  // Frees its own block, if it still has one.
  ~FloatArray() { FreeFloatBlock(borrowing_ ? own_ : data_); }

  // Number of floats.
  size_t size() const { return size_; }
  // Whether it holds no floats.
  bool empty() const { return size_ == 0; }
  // Bytes of the block from data(); at least size() * sizeof(float).
  size_t capacity_bytes() const { return capacity_bytes_; }
  // The floats (null while there is no block).
  float* data() { return data_; }
  const float* data() const { return data_; }
  float& operator[](size_t i) { return data_[i]; }
  const float& operator[](size_t i) const { return data_[i]; }
  const float* begin() const { return data_; }
  const float* end() const { return data_ + size_; }

  // Makes the array `n` floats in a block of at least max(min_bytes, n * sizeof(float)) bytes,
  // so that a caller can put more data behind the floats. Keeps the block, and so the values, if
  // it is big enough; otherwise the values are unspecified (and a borrowing array goes back to
  // a block of its own).
  void Resize(size_t n, size_t min_bytes = 0) {
    const size_t bytes = n * sizeof(float) > min_bytes ? n * sizeof(float) : min_bytes;
    if (bytes > capacity_bytes_) {
      if (borrowing()) EndBorrow();
      if (bytes > capacity_bytes_) {
        void* block = AllocateFloatBlock(bytes);
        FreeFloatBlock(data_);
        data_ = static_cast<float*>(block);
        capacity_bytes_ = bytes;
      }
    }
    size_ = n;
  }

  // Hands the block over (free it with FreeFloatBlock) and leaves the array empty, with no
  // block; null if it had none, or if it is borrowing one (which is not its to give).
  void* Release() {
    if (borrowing()) return nullptr;
    void* block = data_;
    data_ = nullptr;
    size_ = capacity_bytes_ = 0;
    return block;
  }

  // Puts the floats in `bytes` bytes at `block` (16-byte aligned memory the array does not
  // own, such as a reply slot in shared memory, so that whoever fills the array writes there
  // directly) until EndBorrow; the array's own block waits aside. The size is kept, the values
  // are those at `block`.
  void Borrow(void* block, size_t bytes) {
    if (!borrowing_) {
      own_ = data_;
      own_bytes_ = capacity_bytes_;
      borrowing_ = true;
    }
    data_ = static_cast<float*>(block);
    capacity_bytes_ = bytes;
    if (size_ * sizeof(float) > bytes) size_ = bytes / sizeof(float);
  }
  // Goes back to the array's own block (a no-op if not borrowing); the values are unspecified
  // and the size is kept if the block holds it, else zero.
  void EndBorrow() {
    if (!borrowing_) return;
    data_ = own_;
    capacity_bytes_ = own_bytes_;
    own_ = nullptr;
    own_bytes_ = 0;
    borrowing_ = false;
    if (size_ * sizeof(float) > capacity_bytes_) size_ = 0;
  }
  // Whether the floats are in a borrowed block.
  bool borrowing() const { return borrowing_; }

  // The values as a vector (tests and tools).
  std::vector<float> ToVector() const { return std::vector<float>(begin(), end()); }

 private:
  float* data_ = nullptr;
  size_t size_ = 0;
  size_t capacity_bytes_ = 0;
  float* own_ = nullptr;  // the array's own block while it borrows one
  size_t own_bytes_ = 0;
  bool borrowing_ = false;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_POOL_FLOAT_ARRAY_H_

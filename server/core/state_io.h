// The byte stream of env snapshots: fixed-width little-endian values written one after another,
// doubles as their bits, so a restored state has the saved one's bits. The reader checks every
// length and stops at the first short read; what the values mean is checked by their owners.
#ifndef ATCSIM_SERVER_CORE_STATE_IO_H_
#define ATCSIM_SERVER_CORE_STATE_IO_H_

#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace atcsim {

static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__,
              "snapshots are written in the host's byte order, which must be little-endian");

// Appends values to a byte string.
class StateWriter {
 public:
  // One arithmetic value.
  template <typename T>
  void Put(T value) {
    static_assert(std::is_arithmetic_v<T>);
    bytes_.append(reinterpret_cast<const char*>(&value), sizeof(T));
  }
  // A length, then the elements.
  template <typename T>
  void PutVector(const std::vector<T>& values) {
    PutArray(values.data(), values.size());
  }
  // A length, then `count` elements.
  template <typename T>
  void PutArray(const T* values, size_t count) {
    static_assert(std::is_arithmetic_v<T>);
    Put<uint64_t>(count);
    bytes_.append(reinterpret_cast<const char*>(values), count * sizeof(T));
  }
  // A length, then the characters.
  void PutString(std::string_view text) { PutArray(text.data(), text.size()); }

  // What was written so far.
  std::string& bytes() { return bytes_; }

 private:
  std::string bytes_;
};

// Reads what a StateWriter wrote. After a read past the end every read gives zeros and ok() is
// false.
class StateReader {
 public:
  // Reads from `bytes`, which must outlive the reader.
  explicit StateReader(std::string_view bytes) : bytes_(bytes) {}

  // One arithmetic value.
  template <typename T>
  T Get() {
    static_assert(std::is_arithmetic_v<T>);
    T value{};
    if (Take(sizeof(T))) std::memcpy(&value, bytes_.data() + pos_ - sizeof(T), sizeof(T));
    return value;
  }
  // A length, which must equal `expected`, then that many elements into *out (false, and
  // nothing read, when the length differs).
  template <typename T>
  bool GetArray(size_t expected, T* out) {
    static_assert(std::is_arithmetic_v<T>);
    if (Get<uint64_t>() != expected) return Fail();
    if (!Take(expected * sizeof(T))) return false;
    if (expected > 0)
      std::memcpy(out, bytes_.data() + pos_ - expected * sizeof(T), expected * sizeof(T));
    return true;
  }
  // A length of at most `max_count`, then the elements, into *out.
  template <typename T>
  bool GetVector(size_t max_count, std::vector<T>* out) {
    const uint64_t count = Get<uint64_t>();
    if (count > max_count || count * sizeof(T) > remaining()) return Fail();
    out->resize(count);
    pos_ -= sizeof(uint64_t);  // read again, as GetArray's length
    return GetArray(count, out->data());
  }
  // A string of at most `max_length` characters.
  bool GetString(size_t max_length, std::string* out) {
    std::vector<char> chars;
    if (!GetVector(max_length, &chars)) return false;
    out->assign(chars.begin(), chars.end());
    return true;
  }

  // Whether every read so far was within the bytes.
  bool ok() const { return ok_; }
  // Bytes not read yet.
  size_t remaining() const { return bytes_.size() - pos_; }
  // Marks the stream bad (for a value its owner refuses); returns false.
  bool Fail() {
    ok_ = false;
    pos_ = bytes_.size();
    return false;
  }

 private:
  bool Take(size_t n) {
    if (!ok_ || n > remaining()) return Fail();
    pos_ += n;
    return true;
  }

  std::string_view bytes_;
  size_t pos_ = 0;
  bool ok_ = true;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_CORE_STATE_IO_H_

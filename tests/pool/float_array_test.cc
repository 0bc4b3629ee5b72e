#include "server/pool/float_array.h"

#include <catch2/catch.hpp>
#include <cstdint>
#include <utility>

namespace atcsim {
namespace {

TEST_CASE("FloatArray resizes within its block and hands the block over") {
  FloatArray a;
  CHECK(a.empty());
  CHECK(a.data() == nullptr);

  SECTION("a block has room for the floats and the bytes asked behind them") {
    a.Resize(10, 100);
    CHECK(a.size() == 10);
    CHECK(a.capacity_bytes() == 100);
    CHECK(reinterpret_cast<uintptr_t>(a.data()) % 16 == 0);
    a.Resize(30);  // 120 bytes: more than the block
    CHECK(a.capacity_bytes() == 120);
  }

  SECTION("a block big enough is kept, with its values") {
    a.Resize(8);
    for (size_t i = 0; i < 8; ++i) a[i] = static_cast<float>(i);
    const float* block = a.data();
    a.Resize(4);
    a.Resize(8, 16);
    CHECK(a.data() == block);
    CHECK(a.ToVector() == std::vector<float>{0, 1, 2, 3, 4, 5, 6, 7});
  }

  SECTION("Release hands the block over and leaves the array without one") {
    a.Resize(5);
    a[4] = 2.5f;
    void* block = a.Release();
    REQUIRE(block != nullptr);
    CHECK(static_cast<float*>(block)[4] == 2.5f);
    CHECK(a.empty());
    CHECK(a.capacity_bytes() == 0);
    CHECK(a.data() == nullptr);
    CHECK(a.Release() == nullptr);
    a.Resize(5);  // a new block
    CHECK(a.data() != nullptr);
    FreeFloatBlock(block);
  }

  SECTION("a move takes the block") {
    a.Resize(3);
    const float* block = a.data();
    FloatArray b(std::move(a));
    CHECK(b.data() == block);
    CHECK(b.size() == 3);
    CHECK(a.data() == nullptr);  // NOLINT(bugprone-use-after-move): the moved-from state
    CHECK(a.size() == 0);
  }

  SECTION("a borrowed block takes the writes, and the array's own block comes back after") {
    a.Resize(8);
    float* own = a.data();
    alignas(16) float slot[16] = {};
    a.Borrow(slot, sizeof(slot));
    CHECK(a.borrowing());
    CHECK(a.data() == slot);
    CHECK(a.size() == 8);
    CHECK(a.capacity_bytes() == sizeof(slot));
    a.Resize(12, sizeof(slot));  // fits: still the slot
    a[11] = 4.5f;
    CHECK(slot[11] == 4.5f);
    CHECK(a.Release() == nullptr);  // not the array's to hand over
    CHECK(a.data() == slot);
    a.EndBorrow();
    CHECK_FALSE(a.borrowing());
    CHECK(a.data() == own);
    CHECK(a.size() == 0);  // 12 floats do not fit its own 8
    a.EndBorrow();         // a no-op
    CHECK(a.data() == own);
  }

  SECTION("a borrowing array that outgrows the borrowed block goes back to its own") {
    alignas(16) float slot[4] = {};
    a.Borrow(slot, sizeof(slot));  // with no block of its own yet
    a.Resize(2);
    CHECK(a.data() == slot);
    a.Resize(64);
    CHECK_FALSE(a.borrowing());
    CHECK(a.data() != slot);
    CHECK(a.capacity_bytes() >= 64 * sizeof(float));
    a[63] = 1.0f;  // its own memory: the destructor frees it, and not the slot
  }
}

}  // namespace
}  // namespace atcsim

// A specified, portable random number generator: SplitMix64 (Steele, Lea & Flood 2014) with our
// own mapping to doubles. std:: distributions are implementation-defined, so they are not used.
#ifndef ATCSIM_SERVER_CORE_RNG_H_
#define ATCSIM_SERVER_CORE_RNG_H_

#include <cstdint>

namespace atcsim {

// SplitMix64's output function: a bijection on 64-bit integers, so distinct inputs give distinct
// outputs (the scenario sets rely on that to be disjoint).
inline constexpr uint64_t Mix64(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// SplitMix64 stream: the same seed yields the same sequence on every platform.
class Rng {
 public:
  // Starts the stream at the given seed.
  explicit Rng(uint64_t seed) : state_(seed) {}

  // Next 64 random bits.
  uint64_t NextU64() {
    state_ += 0x9E3779B97F4A7C15ULL;
    return Mix64(state_);
  }

  // Uniform double in [0, 1) with 53 random bits.
  double NextUnit() { return static_cast<double>(NextU64() >> 11) * 0x1.0p-53; }

  // Uniform double in [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * NextUnit(); }

 private:
  uint64_t state_;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_CORE_RNG_H_

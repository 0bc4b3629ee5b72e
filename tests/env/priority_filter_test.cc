#include "server/env/priority_filter.h"

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <vector>

#include "server/core/rng.h"

namespace atcsim {
namespace {

TEST_CASE("The paper's first three-agent example executes the highest priority") {
  // Actions (p, turn): (0.3, 0.44), (0.5, -0.2), (0.9, 0.1): the last is executed.
  const float p[] = {0.3f, 0.5f, 0.9f};
  CHECK(PriorityFilter(p, nullptr, 3, 1) == std::vector<int>{2});
}

TEST_CASE("The paper's second example: the best priority is negative, so nothing runs") {
  const float p[] = {-0.7f, -0.1f, -0.4f};
  CHECK(PriorityFilter(p, nullptr, 3, 1).empty());
}

TEST_CASE("Priority filter edge cases") {
  SECTION("zero priority is executed") {
    const float p[] = {-0.5f, 0.0f};
    CHECK(PriorityFilter(p, nullptr, 2, 1) == std::vector<int>{1});
  }
  SECTION("ties go to the lowest slot") {
    const float p[] = {0.2f, 0.7f, 0.7f, 0.7f};
    CHECK(PriorityFilter(p, nullptr, 4, 1) == std::vector<int>{1});
    CHECK(PriorityFilter(p, nullptr, 4, 2) == (std::vector<int>{1, 2}));
  }
  SECTION("ineligible slots are ignored") {
    const float p[] = {0.9f, 0.1f, 0.5f};
    const uint8_t eligible[] = {0, 1, 1};
    CHECK(PriorityFilter(p, eligible, 3, 1) == std::vector<int>{2});
  }
  SECTION("k actions, highest first, negatives dropped") {
    const float p[] = {0.1f, -0.2f, 0.8f, 0.4f, -0.9f};
    CHECK(PriorityFilter(p, nullptr, 5, 3) == (std::vector<int>{2, 3, 0}));
    CHECK(PriorityFilter(p, nullptr, 5, 10) == (std::vector<int>{2, 3, 0}));
  }
  SECTION("NaN priorities never win") {
    const float p[] = {NAN, 0.1f};
    CHECK(PriorityFilter(p, nullptr, 2, 1) == std::vector<int>{1});
  }
  SECTION("strided input reads the priority column") {
    const float joint[] = {0.2f, 1.0f, 0.6f, -1.0f, 0.4f, 0.5f};
    int out[1];
    CHECK(PriorityFilterInto(joint, 2, nullptr, 3, 1, out) == 1);
    CHECK(out[0] == 1);
  }
}

TEST_CASE("Priority filter equals a sort-based reference on random inputs") {
  Rng rng(11);
  for (int trial = 0; trial < 5000; ++trial) {
    const int slots = 1 + trial % 23;
    const int k = 1 + trial % 4;
    std::vector<float> p(slots);
    std::vector<uint8_t> eligible(slots);
    for (int i = 0; i < slots; ++i) {
      // Coarse values, so ties are common.
      p[i] = static_cast<float>(std::floor(rng.Uniform(-4.0, 4.0))) / 4.0f;
      eligible[i] = rng.Uniform(0.0, 1.0) < 0.8;
    }
    std::vector<int> want;
    for (int i = 0; i < slots; ++i) {
      if (eligible[i] && p[i] >= 0.0f) want.push_back(i);
    }
    std::stable_sort(want.begin(), want.end(), [&](int a, int b) { return p[a] > p[b]; });
    if (static_cast<int>(want.size()) > k) want.resize(k);
    INFO("trial " << trial << ", k = " << k);
    CHECK(PriorityFilter(p.data(), eligible.data(), slots, k) == want);
  }
}

TEST_CASE("The strided filter reads the priority column for every k") {
  // Joint actions (priority, turn): turns are chosen to reverse the priorities' order, so a
  // filter that reads the wrong column picks other slots.
  Rng rng(29);
  for (int trial = 0; trial < 3000; ++trial) {
    const int slots = 1 + trial % 23;
    const int k = 1 + trial % 5;
    std::vector<float> joint(2 * slots);
    std::vector<uint8_t> eligible(slots);
    for (int i = 0; i < slots; ++i) {
      joint[2 * i] = static_cast<float>(std::floor(rng.Uniform(-4.0, 4.0))) / 4.0f;
      joint[2 * i + 1] = -joint[2 * i] + static_cast<float>(rng.Uniform(-0.1, 0.1));
      eligible[i] = rng.Uniform(0.0, 1.0) < 0.8;
    }
    std::vector<int> want;
    for (int i = 0; i < slots; ++i) {
      if (eligible[i] && joint[2 * i] >= 0.0f) want.push_back(i);
    }
    std::stable_sort(want.begin(), want.end(),
                     [&](int a, int b) { return joint[2 * a] > joint[2 * b]; });
    if (static_cast<int>(want.size()) > k) want.resize(k);
    std::vector<int> out(k);
    const int chosen = PriorityFilterInto(joint.data(), 2, eligible.data(), slots, k, out.data());
    out.resize(chosen);
    INFO("trial " << trial << ", k = " << k);
    CHECK(out == want);
  }
}

}  // namespace
}  // namespace atcsim

#include "server/core/spatial_grid.h"

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdlib>
#include <vector>

#include "server/core/rng.h"

namespace atcsim {
namespace {

// Random points in a square, with a few far outliers among them.
void RandomPoints(uint64_t seed, int count, double side, std::vector<double>* x,
                  std::vector<double>* y) {
  Rng rng(seed);
  x->resize(count);
  y->resize(count);
  for (int k = 0; k < count; ++k) {
    const bool outlier = rng.Uniform(0, 1) < 0.02;
    (*x)[k] = outlier ? rng.Uniform(-1e5, 1e5) : rng.Uniform(0, side);
    (*y)[k] = outlier ? rng.Uniform(-1e5, 1e5) : rng.Uniform(0, side);
  }
}

TEST_CASE("Every point is in its own cell once, ascending within the cell") {
  for (uint64_t seed = 0; seed < 20; ++seed) {
    std::vector<double> x, y;
    const int count = 1 + static_cast<int>(seed * 37 % 500);
    RandomPoints(seed, count, 200.0, &x, &y);
    UniformGrid grid;
    grid.Build(x.data(), y.data(), count, 5.0);
    REQUIRE(grid.cell() > 5.0);
    REQUIRE(static_cast<long>(grid.cols()) * grid.rows() <= 2L * count + 3);
    std::vector<int> seen(count, 0);
    for (int row = 0; row < grid.rows(); ++row) {
      for (int col = 0; col < grid.cols(); ++col) {
        for (const int* k = grid.begin(col, row); k != grid.end(col, row); ++k) {
          if (k != grid.begin(col, row)) REQUIRE(k[-1] < *k);
          REQUIRE(grid.col_of(*k) == col);
          REQUIRE(grid.row_of(*k) == row);
          REQUIRE(grid.Col(x[*k]) == col);
          REQUIRE(grid.Row(y[*k]) == row);
          ++seen[*k];
        }
      }
    }
    for (int k = 0; k < count; ++k) REQUIRE(seen[k] == 1);
  }
}

TEST_CASE("Points closer than the minimum cell lie in the same or adjacent cells") {
  UniformGrid grid;
  SECTION("random pairs, some exactly on cell edges") {
    for (uint64_t seed = 0; seed < 20; ++seed) {
      std::vector<double> x, y;
      RandomPoints(seed, 400, 100.0, &x, &y);
      grid.Build(x.data(), y.data(), 400, 5.0);
      Rng rng(seed + 100);
      for (int t = 0; t < 2000; ++t) {
        // A position anywhere, on a cell's edge half of the time, and one just under 5 away.
        double px = rng.Uniform(-20, 120), py = rng.Uniform(-20, 120);
        if (t % 2 == 0) px = grid.x0() + std::round(px / grid.cell()) * grid.cell();
        const double angle = rng.Uniform(0, 2 * M_PI);
        const double qx = px + 4.999999 * std::cos(angle), qy = py + 4.999999 * std::sin(angle);
        REQUIRE(std::abs(grid.Col(px) - grid.Col(qx)) <= 1);
        REQUIRE(std::abs(grid.Row(py) - grid.Row(qy)) <= 1);
      }
    }
  }
  SECTION("no points, one point, and all points in one place") {
    grid.Build(nullptr, nullptr, 0, 5.0);
    REQUIRE(grid.cols() == 1);
    REQUIRE(grid.begin(0, 0) == grid.end(0, 0));
    const std::vector<double> same(7, 3.25);
    grid.Build(same.data(), same.data(), 7, 5.0);
    REQUIRE(grid.cols() * grid.rows() == 1);
    REQUIRE(grid.end(0, 0) - grid.begin(0, 0) == 7);
    REQUIRE(grid.Col(-1e300) == 0);
    REQUIRE(grid.Col(1e300) == 0);
  }
}

}  // namespace
}  // namespace atcsim

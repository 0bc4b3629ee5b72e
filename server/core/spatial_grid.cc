#include "server/core/spatial_grid.h"

#include <algorithm>
#include <cmath>

namespace atcsim {

namespace {
// Clamped in double first, so a far position cannot overflow the int.
int ClampedIndex(double offset, double cell, int count) {
  const double index = std::floor(offset / cell);
  return static_cast<int>(std::min(std::max(index, 0.0), static_cast<double>(count - 1)));
}
}  // namespace

int UniformGrid::Col(double x) const { return ClampedIndex(x - x0_, cell_, cols_); }

int UniformGrid::Row(double y) const { return ClampedIndex(y - y0_, cell_, rows_); }

void UniformGrid::Build(const double* x, const double* y, int count, double min_cell) {
  double x_min = 0, x_max = 0, y_min = 0, y_max = 0;
  if (count > 0) {
    x_min = x_max = x[0];
    y_min = y_max = y[0];
  }
  for (int k = 1; k < count; ++k) {
    x_min = std::min(x_min, x[k]);
    x_max = std::max(x_max, x[k]);
    y_min = std::min(y_min, y[k]);
    y_max = std::max(y_max, y[k]);
  }
  const double w = x_max - x_min, h = y_max - y_min;
  const double n = std::max(count, 1);
  // The margin keeps a pair closer than min_cell within adjacent cells despite the rounding of
  // the offsets and divisions (far below 1e-6 NM at any position an episode reaches).
  const double narrowest = min_cell * (1 + 1e-9) + 1e-6;
  cell_ = std::max({narrowest, std::sqrt(w * h / n), (w + h) / n});
  x0_ = x_min;
  y0_ = y_min;
  cols_ = static_cast<int>(w / cell_) + 1;
  rows_ = static_cast<int>(h / cell_) + 1;

  col_of_.resize(count);
  row_of_.resize(count);
  start_.assign(static_cast<size_t>(cols_) * rows_ + 1, 0);
  for (int k = 0; k < count; ++k) {
    col_of_[k] = Col(x[k]);
    row_of_[k] = Row(y[k]);
    ++start_[Cell(col_of_[k], row_of_[k]) + 1];
  }
  for (size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
  items_.resize(count);
  // Filled in ascending k, so each cell's points stay ascending; start_[c] walks to the end of
  // cell c and is moved back afterwards.
  for (int k = 0; k < count; ++k) items_[start_[Cell(col_of_[k], row_of_[k])]++] = k;
  for (size_t c = start_.size() - 1; c > 0; --c) start_[c] = start_[c - 1];
  start_[0] = 0;
}

}  // namespace atcsim

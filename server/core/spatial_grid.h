// A uniform grid over a set of points, rebuilt from scratch whenever the points move: the
// candidates for every pair closer than the cell width lie in the same or adjacent cells, so
// pair searches at a fixed density cost about linearly in the number of points.
#ifndef ATCSIM_SERVER_CORE_SPATIAL_GRID_H_
#define ATCSIM_SERVER_CORE_SPATIAL_GRID_H_

#include <vector>

namespace atcsim {

// From how many present aircraft on the simulator counts intrusions, and the observation builder
// finds neighbours, through a UniformGrid instead of over all pairs: where atcsim-bench-core's
// grid rows cross over. Either path gives the same bits.
constexpr int kIntrusionGridMinPresent = 400;
constexpr int kNeighbourGridMinPresent = 1000;

// Points binned into square cells over their bounding box. Read-only between Builds.
class UniformGrid {
 public:
  // Bins points k < count at (x[k], y[k]) (finite). Cells are wider than min_cell (> 0), by a
  // margin that covers rounding, and wide enough that there are at most about 2 * count + 1 of
  // them, so a point far from the rest widens the cells rather than multiplying them.
  void Build(const double* x, const double* y, int count, double min_cell);

  // Columns (along x) and rows (along y).
  int cols() const { return cols_; }
  int rows() const { return rows_; }
  // Cell width.
  double cell() const { return cell_; }
  // The column and row of a position, clamped into the grid: clamping keeps two positions
  // closer than cell() at most one column and one row apart.
  int Col(double x) const;
  int Row(double y) const;
  // Lower-left corner of the grid.
  double x0() const { return x0_; }
  double y0() const { return y0_; }

  // The points of cell (col, row) as indices into Build's arrays, ascending: [begin, end).
  const int* begin(int col, int row) const { return items_.data() + start_[Cell(col, row)]; }
  const int* end(int col, int row) const { return items_.data() + start_[Cell(col, row) + 1]; }
  // The cell of point k.
  int col_of(int k) const { return col_of_[k]; }
  int row_of(int k) const { return row_of_[k]; }

 private:
  int Cell(int col, int row) const { return row * cols_ + col; }

  double x0_ = 0, y0_ = 0, cell_ = 1;
  int cols_ = 1, rows_ = 1;
  std::vector<int> start_;  // cols * rows + 1 offsets into items_ (a counting sort)
  std::vector<int> items_;  // point indices by cell, ascending within a cell
  std::vector<int> col_of_, row_of_;
};

}  // namespace atcsim

#endif  // ATCSIM_SERVER_CORE_SPATIAL_GRID_H_

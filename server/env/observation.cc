#include "server/env/observation.h"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstring>

#include "server/core/det_math.h"

namespace atcsim {

namespace {
constexpr int kStandardOwn = 4, kStandardPerNeighbour = 8;
constexpr int kBadeaOwn = 4, kBadeaPerNeighbour = 5;

// The `count` standard neighbour blocks (kStandardPerNeighbour floats each, block r at
// out[8 * r]), indexed by neighbour rank: the present flag, the relative position and velocity in
// the observer's frame (y ahead along the heading h = (sin, cos), x to the right r = (cos, -sin)),
// the distance, and the time to and distance at the closest point of approach. Branch-free over
// arrays, so the divisions and square roots of different neighbours share vector instructions,
// and written whole blocks at a time, so each lands in its observation with one 32-byte copy.
static_assert(kStandardPerNeighbour == 8, "StandardNeighbourBlocks writes 8 floats per block");
__attribute__((noinline)) void StandardNeighbourBlocks(
    size_t count, const double* __restrict hs, const double* __restrict hc, double cap_h,
    const double* __restrict rx, const double* __restrict ry, const double* __restrict ux,
    const double* __restrict uy, const double* __restrict key, float* __restrict out) {
  for (size_t r = 0; r < count; ++r) {
    const double uu = ux[r] * ux[r] + uy[r] * uy[r];
    // Hours to closest approach: uu == 0 implies a zero numerator, so dividing by DBL_MIN
    // instead gives 0.
    double t_h = -(rx[r] * ux[r] + ry[r] * uy[r]) / std::max(uu, DBL_MIN);
    t_h = std::min(std::max(t_h, 0.0), cap_h);
    const double cx = rx[r] + ux[r] * t_h, cy = ry[r] + uy[r] * t_h;
    float* block = out + 8 * r;
    block[0] = 1.0f;
    block[1] = static_cast<float>(rx[r] * hc[r] - ry[r] * hs[r]);
    block[2] = static_cast<float>(rx[r] * hs[r] + ry[r] * hc[r]);
    block[3] = static_cast<float>(ux[r] * hc[r] - uy[r] * hs[r]);
    block[4] = static_cast<float>(ux[r] * hs[r] + uy[r] * hc[r]);
    block[5] = static_cast<float>(std::sqrt(key[r]));
    block[6] = static_cast<float>(t_h * 3600.0);
    block[7] = static_cast<float>(std::sqrt(cx * cx + cy * cy));
  }
}
}  // namespace

ObservationBuilder::ObservationBuilder(const EnvConfig& config)
    : config_(config),
      obs_dim_(config.observation == ObservationKind::kStandard
                   ? kStandardOwn + kStandardPerNeighbour * config.num_neighbours
                   : kBadeaOwn + kBadeaPerNeighbour * config.num_neighbours) {}

ObservationBuilder::Scratch& ObservationBuilder::ThreadScratch() {
  thread_local Scratch scratch;
  return scratch;
}

void ObservationBuilder::ForgetNeighbours() { std::fill(hint_.begin(), hint_.end(), -1); }

void ObservationBuilder::ScanNearest() {
  const int n = config_.num_neighbours;
  const int p = static_cast<int>(s_->keys.size());
  const double* __restrict keys = s_->keys.data();
  double* __restrict best_key = s_->best_key.data();
  int* __restrict best_index = s_->best_index.data();
  for (int m = 0; m < n; ++m) best_key[m] = INFINITY;
  double worst = INFINITY;
  for (int k = 0; k < p; ++k) {
    const double key = keys[k];
    // Strict <: an equal key never displaces a lower k.
    if (key < worst) {
      int pos = n - 1;
      while (pos > 0 && key < best_key[pos - 1]) {
        best_key[pos] = best_key[pos - 1];
        best_index[pos] = best_index[pos - 1];
        --pos;
      }
      best_key[pos] = key;
      best_index[pos] = k;
      worst = best_key[n - 1];
    }
  }
}

template <typename KeyOf>
int ObservationBuilder::SelectNearest(int observer, int self_index, double grid_x, double grid_y,
                                      KeyOf key_of) {
  const int n = config_.num_neighbours;
  const int p = static_cast<int>(s_->keys.size());
  double* __restrict keys = s_->keys.data();
  double* __restrict best_key = s_->best_key.data();
  int* __restrict best_index = s_->best_index.data();
  int* hint = hint_.data() + static_cast<size_t>(observer) * n;
  const int want = std::min(n, p - (self_index >= 0 ? 1 : 0));
  if (s_->use_grid) {
    GridNearest(grid_x, grid_y, self_index, key_of);
    RememberNeighbours(hint, want);
    return want;
  }

  // Any n distinct other present aircraft lie within the largest of their keys, so the n nearest
  // do too: when nothing else does, those n are the n nearest. Last step's neighbours usually
  // still are, which turns the selection into a count fused with the key loop.
  bool hinted = want == n && hint[0] >= 0;
  double bound = -INFINITY;
  for (int r = 0; r < n && hinted; ++r) {
    const int k = s_->index_of_slot[hint[r]];
    hinted = k >= 0;
    if (hinted) {
      best_index[r] = k;
      best_key[r] = key_of(k);  // the same expression as below, so the same bits
      bound = std::max(bound, best_key[r]);
    }
  }
  if (!hinted) bound = -INFINITY;  // admits nothing
  int64_t within = 0;              // 64-bit, the width of the keys, so the loop vectorises
  for (int k = 0; k < p; ++k) {
    const double key = key_of(k);
    keys[k] = key;
    within += key <= bound;
  }
  const int64_t self_within = self_index >= 0 && keys[self_index] <= bound ? 1 : 0;
  // Either way the selection finds `want` neighbours (hinted implies want == n).
  if (hinted && within == n + self_within) {
    // Order by (key, k); last step's order usually still holds, so this rarely moves anything.
    for (int a = 1; a < n; ++a) {
      const double key = best_key[a];
      const int index = best_index[a];
      int pos = a;
      while (pos > 0 && (key < best_key[pos - 1] ||
                         (key == best_key[pos - 1] && index < best_index[pos - 1]))) {
        best_key[pos] = best_key[pos - 1];
        best_index[pos] = best_index[pos - 1];
        --pos;
      }
      best_key[pos] = key;
      best_index[pos] = index;
    }
  } else {
    if (self_index >= 0) keys[self_index] = INFINITY;  // never selected
    ScanNearest();
  }
  RememberNeighbours(hint, want);
  return want;
}

void ObservationBuilder::RememberNeighbours(int* hint, int want) {
  const int n = config_.num_neighbours;
  if (want == n) {
    for (int r = 0; r < n; ++r) hint[r] = s_->slot[s_->best_index[r]];
  } else {
    hint[0] = -1;
  }
}

template <typename KeyOf>
void ObservationBuilder::GridNearest(double grid_x, double grid_y, int self_index, KeyOf key_of) {
  const int n = config_.num_neighbours;
  const UniformGrid& grid = s_->grid;
  double* __restrict best_key = s_->best_key.data();
  int* __restrict best_index = s_->best_index.data();
  int found = 0;
  // Ordered by (key, k), as the scan over all k ascending orders them.
  const auto offer = [&](int k) {
    const double key = key_of(k);
    const auto before = [&](int pos) {
      return key < best_key[pos] || (key == best_key[pos] && k < best_index[pos]);
    };
    if (found == n && !before(n - 1)) return;
    int pos = found < n ? found++ : n - 1;
    while (pos > 0 && before(pos - 1)) {
      best_key[pos] = best_key[pos - 1];
      best_index[pos] = best_index[pos - 1];
      --pos;
    }
    best_key[pos] = key;
    best_index[pos] = k;
  };
  const auto visit = [&](int col, int row) {
    for (const int* k = grid.begin(col, row); k != grid.end(col, row); ++k) {
      if (*k != self_index) offer(*k);
    }
  };
  const int cols = grid.cols(), rows = grid.rows();
  const int col = grid.Col(grid_x), row = grid.Row(grid_y);
  // Rings of cells around the observer's, outward, until the block visited holds the n nearest:
  // every point outside it is farther than the block's nearest unvisited edge.
  for (int r = 0;; ++r) {
    const int c_lo = col - r, c_hi = col + r, r_lo = row - r, r_hi = row + r;
    for (int y = std::max(r_lo, 0); y <= std::min(r_hi, rows - 1); ++y) {
      if (y == r_lo || y == r_hi) {
        for (int x = std::max(c_lo, 0); x <= std::min(c_hi, cols - 1); ++x) visit(x, y);
      } else {
        if (c_lo >= 0) visit(c_lo, y);
        if (c_hi < cols) visit(c_hi, y);
      }
    }
    if (c_lo <= 0 && r_lo <= 0 && c_hi >= cols - 1 && r_hi >= rows - 1) return;
    if (found < n) continue;
    double gap = INFINITY;
    if (c_lo > 0) gap = std::min(gap, grid_x - (grid.x0() + c_lo * grid.cell()));
    if (c_hi < cols - 1) gap = std::min(gap, grid.x0() + (c_hi + 1) * grid.cell() - grid_x);
    if (r_lo > 0) gap = std::min(gap, grid_y - (grid.y0() + r_lo * grid.cell()));
    if (r_hi < rows - 1) gap = std::min(gap, grid.y0() + (r_hi + 1) * grid.cell() - grid_y);
    // The margin covers the rounding of the keys and of the cells' edges.
    gap -= 1e-6;
    if (gap > 0 && best_key[n - 1] < gap * gap) return;
  }
}

void ObservationBuilder::Build(const Simulator& sim, const DriftCache& drift,
                               const uint8_t* observe, float* obs) {
  const std::vector<int>& present = sim.present_list();
  const size_t p = present.size();
  const int m = sim.num_aircraft();
  s_ = &ThreadScratch();
  s_->best_key.resize(config_.num_neighbours);
  s_->best_index.resize(config_.num_neighbours);
  s_->px.resize(p);
  s_->py.resize(p);
  s_->pvx.resize(p);
  s_->pvy.resize(p);
  s_->keys.resize(p);
  s_->slot.assign(present.begin(), present.end());
  s_->index_of_slot.assign(m, -1);
  hint_.resize(static_cast<size_t>(m) * config_.num_neighbours, -1);
  for (size_t k = 0; k < p; ++k) {
    const int j = present[k];
    s_->px[k] = sim.x(j);
    s_->py[k] = sim.y(j);
    s_->pvx[k] = sim.vx_kt(j);
    s_->pvy[k] = sim.vy_kt(j);
    s_->index_of_slot[j] = static_cast<int>(k);
  }
  const bool standard = config_.observation == ObservationKind::kStandard;
  const int n = config_.num_neighbours;
  s_->use_grid = static_cast<int>(p) >= grid_min_present_;
  if (s_->use_grid) {
    // Over the positions the keys measure: now (standard) or after the look-ahead (Badea).
    const double ahead_h = standard ? 0.0 : config_.badea_lookahead_s / 3600.0;
    s_->gx.resize(p);
    s_->gy.resize(p);
    for (size_t k = 0; k < p; ++k) {
      s_->gx[k] = s_->px[k] + s_->pvx[k] * ahead_h;
      s_->gy[k] = s_->py[k] + s_->pvy[k] * ahead_h;
    }
    s_->grid.Build(s_->gx.data(), s_->gy.data(), static_cast<int>(p), sim.config().separation_nm);
  }
  const size_t max_pairs = static_cast<size_t>(m) * n;
  if (standard) {
    for (std::vector<double>* v : {&s_->pair.rx, &s_->pair.ry, &s_->pair.ux, &s_->pair.uy,
                                   &s_->pair.key, &s_->pair.hs, &s_->pair.hc}) {
      v->resize(max_pairs);
    }
    s_->pair.out.resize(max_pairs);
    s_->pair.blocks.resize(kStandardPerNeighbour * max_pairs);
  }
  size_t pairs = 0;
  for (int i = 0; i < m; ++i) {
    float* out = obs + static_cast<long>(i) * obs_dim_;
    if (!observe[i]) {
      std::fill(out, out + obs_dim_, 0.0f);
    } else if (standard) {
      pairs = QueueStandard(sim, drift, i, out, pairs);
    } else {
      BuildBadea(sim, drift, i, out);
    }
  }
  if (!standard || pairs == 0) return;
  // All observers' neighbour pairs in one branch-free pass: the divisions and square roots of
  // different pairs overlap instead of each observer waiting on its own.
  float* blocks = s_->pair.blocks.data();
  StandardNeighbourBlocks(pairs, s_->pair.hs.data(), s_->pair.hc.data(),
                          config_.cpa_time_cap_s / 3600.0, s_->pair.rx.data(), s_->pair.ry.data(),
                          s_->pair.ux.data(), s_->pair.uy.data(), s_->pair.key.data(), blocks);
  for (size_t q = 0; q < pairs; ++q) {
    std::memcpy(s_->pair.out[q], blocks + kStandardPerNeighbour * q,
                kStandardPerNeighbour * sizeof(float));
  }
}

size_t ObservationBuilder::QueueStandard(const Simulator& sim, const DriftCache& drift, int i,
                                         float* out, size_t pairs) {
  out[0] = static_cast<float>(drift.sin[i]);
  out[1] = static_cast<float>(drift.cos[i]);
  out[2] = static_cast<float>(drift.distance_nm[i]);
  out[3] = static_cast<float>(sim.speed_kt(i));

  const double xi = sim.x(i), yi = sim.y(i);
  const double* __restrict px = s_->px.data();
  const double* __restrict py = s_->py.data();
  const int count = SelectNearest(i, s_->index_of_slot[i], xi, yi, [=](int k) {
    const double dx = px[k] - xi, dy = py[k] - yi;
    return dx * dx + dy * dy;
  });
  const double vxi = sim.vx_kt(i), vyi = sim.vy_kt(i);
  const double hs = sim.heading_sin(i), hc = sim.heading_cos(i);
  float* nb = out + kStandardOwn;
  for (int r = 0; r < config_.num_neighbours; ++r, nb += kStandardPerNeighbour) {
    if (r >= count) {
      std::fill(nb, nb + kStandardPerNeighbour, 0.0f);
      continue;
    }
    const int k = s_->best_index[r];
    s_->pair.rx[pairs] = px[k] - xi;
    s_->pair.ry[pairs] = py[k] - yi;
    s_->pair.ux[pairs] = s_->pvx[k] - vxi;
    s_->pair.uy[pairs] = s_->pvy[k] - vyi;
    s_->pair.key[pairs] = s_->best_key[r];
    s_->pair.hs[pairs] = hs;
    s_->pair.hc[pairs] = hc;
    s_->pair.out[pairs] = nb;
    ++pairs;
  }
  return pairs;
}

void ObservationBuilder::BuildBadea(const Simulator& sim, const DriftCache& drift, int i,
                                    float* out) {
  out[0] = static_cast<float>(sim.speed_kt(i));
  out[1] = static_cast<float>(sim.speed_kt(i));  // speed is not controlled: optimal == assigned
  out[2] = static_cast<float>(drift.sin[i]);
  out[3] = static_cast<float>(drift.cos[i]);

  const double xi = sim.x(i), yi = sim.y(i);
  const double ahead_h = config_.badea_lookahead_s / 3600.0;
  const double vxi = sim.vx_kt(i), vyi = sim.vy_kt(i);
  const double* __restrict px = s_->px.data();
  const double* __restrict py = s_->py.data();
  const double* __restrict pvx = s_->pvx.data();
  const double* __restrict pvy = s_->pvy.data();
  const double gx = xi + vxi * ahead_h, gy = yi + vyi * ahead_h;
  const int count = SelectNearest(i, s_->index_of_slot[i], gx, gy, [=](int k) {
    const double ax = px[k] - xi + (pvx[k] - vxi) * ahead_h;
    const double ay = py[k] - yi + (pvy[k] - vyi) * ahead_h;
    return ax * ax + ay * ay;
  });
  float* nb = out + kBadeaOwn;
  const float pad = static_cast<float>(config_.badea_pad_distance_nm);
  for (int n = 0; n < config_.num_neighbours; ++n, nb += kBadeaPerNeighbour) {
    if (n >= count) {
      nb[0] = pad;
      nb[1] = pad;
      nb[2] = nb[3] = nb[4] = 0.0f;
      continue;
    }
    const int k = s_->best_index[n];
    const double dx = px[k] - xi, dy = py[k] - yi;
    nb[0] = static_cast<float>(std::sqrt(dx * dx + dy * dy));
    nb[1] = static_cast<float>(std::sqrt(s_->best_key[n]));
    nb[2] = static_cast<float>(dx);
    nb[3] = static_cast<float>(dy);
    nb[4] =
        static_cast<float>(detmath::WrapDeg180(sim.heading_deg(s_->slot[k]) - sim.heading_deg(i)));
  }
}

namespace {
// Kept out of line: inlined after the resizes, gcc 12 no longer vectorises the loop.
__attribute__((noinline)) void FillDrift(const Simulator& sim, double* __restrict s,
                                         double* __restrict c, double* __restrict abs_deg,
                                         double* __restrict distance) {
  const int m = sim.num_aircraft();
  for (int i = 0; i < m; ++i) {
    double raw_s, raw_c;
    const bool at_exit = sim.DriftSinCosUnchecked(i, &raw_s, &raw_c, &distance[i]);
    s[i] = at_exit ? 0.0 : raw_s;
    c[i] = at_exit ? 1.0 : raw_c;
    // From the raw values, so gcc computes them unconditionally and vectorises; on the exit point
    // both (±0, ±0) and (0, 1) give 0.
    abs_deg[i] = detmath::AbsAtan2(raw_s, raw_c) * detmath::kRadToDeg;
  }
}
}  // namespace

void DriftCache::Update(const Simulator& sim) {
  const int m = sim.num_aircraft();
  sin.resize(m);
  cos.resize(m);
  abs_deg.resize(m);
  distance_nm.resize(m);
  // Every slot, removed ones too: a straight branch-free loop is cheaper than skipping them.
  FillDrift(sim, sin.data(), cos.data(), abs_deg.data(), distance_nm.data());
}

}  // namespace atcsim

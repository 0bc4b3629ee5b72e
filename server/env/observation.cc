#include "server/env/observation.h"

#include <algorithm>
#include <cfloat>
#include <cmath>

#include "server/core/det_math.h"

namespace atcsim {

namespace {
constexpr int kStandardOwn = 4, kStandardPerNeighbour = 8;
constexpr int kBadeaOwn = 4, kBadeaPerNeighbour = 5;
}  // namespace

ObservationBuilder::ObservationBuilder(const EnvConfig& config)
    : config_(config),
      obs_dim_(config.observation == ObservationKind::kStandard
                   ? kStandardOwn + kStandardPerNeighbour * config.num_neighbours
                   : kBadeaOwn + kBadeaPerNeighbour * config.num_neighbours),
      best_key_(config.num_neighbours),
      best_index_(config.num_neighbours) {}

int ObservationBuilder::SelectNearest(int self_index) {
  const int n = config_.num_neighbours;
  const int p = static_cast<int>(keys_.size());
  double* __restrict keys = keys_.data();
  double* __restrict best_key = best_key_.data();
  int* __restrict best_index = best_index_.data();
  if (self_index >= 0) keys[self_index] = INFINITY;  // never selected
  for (int m = 0; m < n; ++m) best_key[m] = INFINITY;
  double worst = INFINITY;
  for (int k = 0; k < p; ++k) {
    const double key = keys[k];
    // Rarely taken once the list fills. Strict <: an equal key never displaces a lower slot.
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
  return std::min(n, p - (self_index >= 0 ? 1 : 0));
}

void ObservationBuilder::Build(const Simulator& sim, const DriftCache& drift,
                               const uint8_t* observe, float* obs) {
  const std::vector<int>& present = sim.present_list();
  const size_t p = present.size();
  px_.resize(p);
  py_.resize(p);
  pvx_.resize(p);
  pvy_.resize(p);
  keys_.resize(p);
  slot_.assign(present.begin(), present.end());
  index_of_slot_.assign(sim.num_aircraft(), -1);
  for (size_t k = 0; k < p; ++k) {
    const int j = present[k];
    px_[k] = sim.x(j);
    py_[k] = sim.y(j);
    pvx_[k] = sim.vx_kt(j);
    pvy_[k] = sim.vy_kt(j);
    index_of_slot_[j] = static_cast<int>(k);
  }
  const int m = sim.num_aircraft();
  for (int i = 0; i < m; ++i) {
    float* out = obs + static_cast<long>(i) * obs_dim_;
    if (!observe[i]) {
      std::fill(out, out + obs_dim_, 0.0f);
    } else if (config_.observation == ObservationKind::kStandard) {
      BuildStandard(sim, drift, i, out);
    } else {
      BuildBadea(sim, drift, i, out);
    }
  }
}

void ObservationBuilder::BuildStandard(const Simulator& sim, const DriftCache& drift, int i,
                                       float* out) {
  out[0] = static_cast<float>(drift.sin[i]);
  out[1] = static_cast<float>(drift.cos[i]);
  out[2] = static_cast<float>(sim.DistanceToExit(i));
  out[3] = static_cast<float>(sim.speed_kt(i));

  const double xi = sim.x(i), yi = sim.y(i);
  const size_t p = keys_.size();
  for (size_t k = 0; k < p; ++k) {
    const double dx = px_[k] - xi, dy = py_[k] - yi;
    keys_[k] = dx * dx + dy * dy;
  }
  const int count = SelectNearest(index_of_slot_[i]);
  // Own frame: y ahead along the heading h = (sin, cos), x to the right r = (cos, -sin).
  const double hs = sim.heading_sin(i), hc = sim.heading_cos(i);
  const double vxi = sim.vx_kt(i), vyi = sim.vy_kt(i);
  const double cap_h = config_.cpa_time_cap_s / 3600.0;
  float* nb = out + kStandardOwn;
  for (int n = 0; n < config_.num_neighbours; ++n, nb += kStandardPerNeighbour) {
    if (n >= count) {
      std::fill(nb, nb + kStandardPerNeighbour, 0.0f);
      continue;
    }
    const int k = best_index_[n];
    const double px = px_[k] - xi, py = py_[k] - yi;
    const double ux = pvx_[k] - vxi, uy = pvy_[k] - vyi;
    const double uu = ux * ux + uy * uy;
    // Hours to closest approach, branch-free: uu == 0 implies a zero numerator, so dividing by
    // DBL_MIN instead gives 0.
    double t_h = -(px * ux + py * uy) / std::max(uu, DBL_MIN);
    t_h = std::min(std::max(t_h, 0.0), cap_h);
    const double cx = px + ux * t_h, cy = py + uy * t_h;
    nb[0] = 1.0f;
    nb[1] = static_cast<float>(px * hc - py * hs);
    nb[2] = static_cast<float>(px * hs + py * hc);
    nb[3] = static_cast<float>(ux * hc - uy * hs);
    nb[4] = static_cast<float>(ux * hs + uy * hc);
    nb[5] = static_cast<float>(std::sqrt(best_key_[n]));
    nb[6] = static_cast<float>(t_h * 3600.0);
    nb[7] = static_cast<float>(std::sqrt(cx * cx + cy * cy));
  }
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
  const size_t p = keys_.size();
  for (size_t k = 0; k < p; ++k) {
    const double px = px_[k] - xi + (pvx_[k] - vxi) * ahead_h;
    const double py = py_[k] - yi + (pvy_[k] - vyi) * ahead_h;
    keys_[k] = px * px + py * py;
  }
  const int count = SelectNearest(index_of_slot_[i]);
  float* nb = out + kBadeaOwn;
  const float pad = static_cast<float>(config_.badea_pad_distance_nm);
  for (int n = 0; n < config_.num_neighbours; ++n, nb += kBadeaPerNeighbour) {
    if (n >= count) {
      nb[0] = pad;
      nb[1] = pad;
      nb[2] = nb[3] = nb[4] = 0.0f;
      continue;
    }
    const int k = best_index_[n];
    const double dx = px_[k] - xi, dy = py_[k] - yi;
    nb[0] = static_cast<float>(std::sqrt(dx * dx + dy * dy));
    nb[1] = static_cast<float>(std::sqrt(best_key_[n]));
    nb[2] = static_cast<float>(dx);
    nb[3] = static_cast<float>(dy);
    nb[4] = static_cast<float>(detmath::WrapDeg180(sim.heading_deg(slot_[k]) - sim.heading_deg(i)));
  }
}

void DriftCache::Update(const Simulator& sim, const uint8_t* which) {
  const int m = sim.num_aircraft();
  sin.resize(m);
  cos.resize(m);
  abs_deg.resize(m);
  for (int i = 0; i < m; ++i) {
    if (!which[i]) continue;
    sim.DriftSinCos(i, &sin[i], &cos[i]);
    abs_deg[i] = std::fabs(detmath::Atan2(sin[i], cos[i])) * detmath::kRadToDeg;
  }
}

}  // namespace atcsim

#include "server/core/simulator.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "server/core/det_math.h"

namespace atcsim {

Status ValidateSimConfig(const SimConfig& c) {
  if (!std::isfinite(c.substep_s) || c.substep_s <= 0) {
    return InvalidField("substep_s", c.substep_s, "must be finite and > 0");
  }
  if (!std::isfinite(c.separation_nm) || c.separation_nm <= 0) {
    return InvalidField("separation_nm", c.separation_nm, "must be finite and > 0");
  }
  if (!std::isfinite(c.exit_radius_nm) || c.exit_radius_nm <= 0) {
    return InvalidField("exit_radius_nm", c.exit_radius_nm, "must be finite and > 0");
  }
  if (!std::isfinite(c.turn_rate_deg_s) || c.turn_rate_deg_s < 0) {
    return InvalidField("turn_rate_deg_s", c.turn_rate_deg_s, "must be finite and >= 0");
  }
  return Status::Ok();
}

Status Simulator::Reset(const Scenario& s) {
  ATCSIM_RETURN_IF_ERROR(ValidateSimConfig(config_));
  ATCSIM_RETURN_IF_ERROR(ValidateScenario(s, config_.exit_radius_nm));
  const int n = static_cast<int>(s.aircraft.size());
  for (Eigen::ArrayXd* a : {&x_, &y_, &exit_x_, &exit_y_, &speed_kt_, &vx_, &vy_, &heading_deg_,
                            &heading_sin_, &heading_cos_, &flown_, &straight_, &moving_}) {
    a->resize(n);
  }
  present_.assign(n, 1);
  in_intrusion_.assign(n, 0);
  actions_.assign(n, 0);
  remaining_turn_deg_.assign(n, 0.0);
  present_list_.resize(n);
  for (int i = 0; i < n; ++i) {
    const AircraftStart& a = s.aircraft[i];
    x_[i] = a.x;
    y_[i] = a.y;
    exit_x_[i] = a.exit_x;
    exit_y_[i] = a.exit_y;
    speed_kt_[i] = a.speed_kt;
    heading_deg_[i] = detmath::BearingDeg(a.exit_x - a.x, a.exit_y - a.y);
    detmath::SinCosDeg(heading_deg_[i], &heading_sin_[i], &heading_cos_[i]);
    vx_[i] = a.speed_kt * heading_sin_[i];
    vy_[i] = a.speed_kt * heading_cos_[i];
    flown_[i] = 0;
    straight_[i] =
        std::sqrt((a.exit_x - a.x) * (a.exit_x - a.x) + (a.exit_y - a.y) * (a.exit_y - a.y));
    moving_[i] = 1.0;
    present_list_[i] = i;
  }
  time_s_ = 0;
  substeps_ = 0;
  last_intrusions_ = 0;
  total_intrusions_ = 0;
  return Status::Ok();
}

void Simulator::Turn(int i, double degrees) {
  if (config_.turn_rate_deg_s > 0) {
    remaining_turn_deg_[i] += degrees;
  } else {
    Rotate(i, degrees);
  }
  ++actions_[i];
}

void Simulator::Rotate(int i, double degrees) {
  double h = std::fmod(heading_deg_[i] + degrees, 360.0);
  if (h < 0) h += 360.0;
  heading_deg_[i] = h;
  detmath::SinCosDeg(h, &heading_sin_[i], &heading_cos_[i]);
  vx_[i] = speed_kt_[i] * heading_sin_[i];
  vy_[i] = speed_kt_[i] * heading_cos_[i];
}

void Simulator::FlyTurns() {
  const double most = config_.turn_rate_deg_s * config_.substep_s;
  for (int i : present_list_) {
    const double remaining = remaining_turn_deg_[i];
    if (remaining == 0.0) continue;
    // The last part is the remainder itself, so the turn ends at exactly 0 left.
    const double part = std::clamp(remaining, -most, most);
    Rotate(i, part);
    remaining_turn_deg_[i] = remaining - part;
  }
}

int Simulator::Advance() {
  if (config_.turn_rate_deg_s > 0) FlyTurns();
  const double hours = config_.substep_s / 3600.0;
  x_ += vx_ * hours * moving_;
  y_ += vy_ * hours * moving_;
  flown_ += speed_kt_ * hours * moving_;
  time_s_ += config_.substep_s;
  ++substeps_;
  const double r2 = config_.exit_radius_nm * config_.exit_radius_nm;
  size_t kept = 0;
  for (int i : present_list_) {
    const double dx = exit_x_[i] - x_[i], dy = exit_y_[i] - y_[i];
    if (dx * dx + dy * dy <= r2) {
      present_[i] = 0;
      moving_[i] = 0.0;
    } else {
      present_list_[kept++] = i;
    }
  }
  present_list_.resize(kept);
  CountIntrusions();
  return last_intrusions_;
}

void Simulator::CountIntrusions() {
  const double s2 = config_.separation_nm * config_.separation_nm;
  std::fill(in_intrusion_.begin(), in_intrusion_.end(), 0);
  const int p = static_cast<int>(present_list_.size());
  // Gathered first, so the pair loop reads contiguous memory and gcc vectorises its count.
  present_x_.resize(p);
  present_y_.resize(p);
  double* __restrict px = present_x_.data();
  double* __restrict py = present_y_.data();
  for (int a = 0; a < p; ++a) {
    px[a] = x_[present_list_[a]];
    py[a] = y_[present_list_[a]];
  }
  if (p >= grid_min_present_) {
    const int64_t count = CountIntrusionsOnGrid();
    last_intrusions_ = static_cast<int>(count);
    total_intrusions_ += count;
    return;
  }
  int64_t count = 0;
  for (int a = 0; a < p; ++a) {
    const double xi = px[a], yi = py[a];
    // One test for the count and the flags, so they cannot disagree.
    const auto intrudes = [=](int b) {
      const double dx = px[b] - xi, dy = py[b] - yi;
      return dx * dx + dy * dy < s2;
    };
    int64_t row = 0;  // 64-bit, the width of the coordinates, so the loop vectorises
    for (int b = a + 1; b < p; ++b) row += intrudes(b);
    if (row == 0) continue;  // the usual case: no intrusion involves aircraft a
    count += row;
    in_intrusion_[present_list_[a]] = 1;
    for (int b = a + 1; b < p; ++b) {
      if (intrudes(b)) in_intrusion_[present_list_[b]] = 1;
    }
  }
  last_intrusions_ = static_cast<int>(count);
  total_intrusions_ += count;
}

int64_t Simulator::CountIntrusionsOnGrid() {
  const double s2 = config_.separation_nm * config_.separation_nm;
  const int p = static_cast<int>(present_list_.size());
  const double* px = present_x_.data();
  const double* py = present_y_.data();
  grid_.Build(px, py, p, config_.separation_nm);
  int64_t count = 0;
  for (int a = 0; a < p; ++a) {
    const double xi = px[a], yi = py[a];
    const int col = grid_.col_of(a), row = grid_.row_of(a);
    int64_t found = 0;
    // Each pair once: later points of a's own cell, then every point of the four cells after it
    // in the half stencil (east, and the three to the north).
    const auto check = [&](const int* b, const int* end) {
      for (; b != end; ++b) {
        // (px[b] - xi)^2 has the bits of (xi - px[b])^2, so pairs test as in the all-pairs loop.
        const double dx = px[*b] - xi, dy = py[*b] - yi;
        if (dx * dx + dy * dy < s2) {
          ++found;
          in_intrusion_[present_list_[*b]] = 1;
        }
      }
    };
    const int* own = grid_.begin(col, row);
    check(std::upper_bound(own, grid_.end(col, row), a), grid_.end(col, row));
    if (col + 1 < grid_.cols()) check(grid_.begin(col + 1, row), grid_.end(col + 1, row));
    if (row + 1 < grid_.rows()) {
      for (int c = std::max(col - 1, 0); c <= std::min(col + 1, grid_.cols() - 1); ++c) {
        check(grid_.begin(c, row + 1), grid_.end(c, row + 1));
      }
    }
    if (found > 0) in_intrusion_[present_list_[a]] = 1;
    count += found;
  }
  return count;
}

int Simulator::CountIntrusionsBruteForce() const {
  int count = 0;
  for (int i = 0; i < num_aircraft(); ++i) {
    for (int j = i + 1; j < num_aircraft(); ++j) {
      if (!present(i) || !present(j)) continue;
      if (std::hypot(x_[i] - x_[j], y_[i] - y_[j]) < config_.separation_nm) ++count;
    }
  }
  return count;
}

void Simulator::SaveState(StateWriter* out) const {
  const size_t n = x_.size();
  for (const Eigen::ArrayXd* a :
       {&x_, &y_, &exit_x_, &exit_y_, &speed_kt_, &vx_, &vy_, &heading_deg_, &heading_sin_,
        &heading_cos_, &flown_, &straight_, &moving_}) {
    out->PutArray(a->data(), n);
  }
  out->PutVector(present_);
  out->PutVector(in_intrusion_);
  out->PutVector(actions_);
  out->PutVector(remaining_turn_deg_);
  out->Put(time_s_);
  out->Put(substeps_);
  out->Put<int64_t>(last_intrusions_);
  out->Put(total_intrusions_);
}

Status Simulator::LoadState(StateReader* in, int num_aircraft) {
  const auto bad = [](const std::string& what) {
    return Status(StatusCode::kInvalidArgument, "simulator state: " + what);
  };
  const size_t n = num_aircraft;
  for (Eigen::ArrayXd* a : {&x_, &y_, &exit_x_, &exit_y_, &speed_kt_, &vx_, &vy_, &heading_deg_,
                            &heading_sin_, &heading_cos_, &flown_, &straight_, &moving_}) {
    a->resize(n);
    if (!in->GetArray(n, a->data())) return bad("an array is short or not of the env's size");
  }
  present_.resize(n);
  in_intrusion_.resize(n);
  actions_.resize(n);
  remaining_turn_deg_.resize(n);
  if (!in->GetArray(n, present_.data()) || !in->GetArray(n, in_intrusion_.data()) ||
      !in->GetArray(n, actions_.data()) || !in->GetArray(n, remaining_turn_deg_.data())) {
    return bad("an array is short or not of the env's size");
  }
  time_s_ = in->Get<double>();
  substeps_ = in->Get<int64_t>();
  const int64_t last = in->Get<int64_t>();
  total_intrusions_ = in->Get<int64_t>();
  if (!in->ok()) return bad("it ends early");
  // Far beyond any episode, and far from where a count could overflow.
  constexpr int64_t kManyCounts = int64_t{1} << 53;
  if (!(std::isfinite(time_s_) && time_s_ >= 0 && time_s_ < 1e15) || substeps_ < 0 ||
      substeps_ > kManyCounts || last < 0 || last > std::numeric_limits<int>::max() ||
      total_intrusions_ < last || total_intrusions_ > kManyCounts) {
    return bad("its clock or intrusion counts are out of range");
  }
  last_intrusions_ = static_cast<int>(last);
  present_list_.clear();
  for (size_t i = 0; i < n; ++i) {
    const bool finite = std::isfinite(x_[i]) && std::isfinite(y_[i]) && std::isfinite(exit_x_[i]) &&
                        std::isfinite(exit_y_[i]) && std::isfinite(vx_[i]) &&
                        std::isfinite(vy_[i]) && std::isfinite(heading_sin_[i]) &&
                        std::isfinite(heading_cos_[i]) && std::isfinite(flown_[i]) &&
                        std::isfinite(straight_[i]) && std::isfinite(remaining_turn_deg_[i]);
    // Far beyond any episode's reach, and small enough that no square overflows.
    constexpr double kFar = 1e9, kFast = 1e5;
    const bool in_range =
        std::fabs(x_[i]) < kFar && std::fabs(y_[i]) < kFar && std::fabs(exit_x_[i]) < kFar &&
        std::fabs(exit_y_[i]) < kFar && speed_kt_[i] > 0 && speed_kt_[i] < kFast &&
        flown_[i] >= 0 && flown_[i] < kFar && straight_[i] >= 0 && straight_[i] < kFar &&
        std::fabs(remaining_turn_deg_[i]) < kFar && heading_deg_[i] >= 0 && heading_deg_[i] < 360;
    if (!finite || !in_range) {
      return bad("aircraft " + std::to_string(i) + " has a non-finite or out-of-range value");
    }
    // The derived values are the heading's and speed's, bit for bit, as Rotate sets them.
    double sin_h, cos_h;
    detmath::SinCosDeg(heading_deg_[i], &sin_h, &cos_h);
    if (sin_h != heading_sin_[i] || cos_h != heading_cos_[i] || vx_[i] != speed_kt_[i] * sin_h ||
        vy_[i] != speed_kt_[i] * cos_h) {
      return bad("aircraft " + std::to_string(i) + "'s velocity is not its heading's");
    }
    if (present_[i] > 1 || in_intrusion_[i] > 1 || moving_[i] != (present_[i] ? 1.0 : 0.0) ||
        actions_[i] < 0 || actions_[i] > (1 << 30)) {
      return bad("aircraft " + std::to_string(i) + " has inconsistent flags or counts");
    }
    if (present_[i]) present_list_.push_back(static_cast<int>(i));
  }
  return Status::Ok();
}

double Simulator::DistanceToExit(int i) const {
  const double dx = exit_x_[i] - x_[i], dy = exit_y_[i] - y_[i];
  return std::sqrt(dx * dx + dy * dy);
}

double Simulator::DriftDeg(int i) const {
  double s, c;
  DriftSinCos(i, &s, &c);
  return detmath::Atan2(s, c) * detmath::kRadToDeg;
}

double Simulator::DistanceOverhead() const {
  double flown = 0, minimum = 0;
  for (int i = 0; i < num_aircraft(); ++i) {
    flown += flown_[i];
    if (present(i)) flown += std::max(0.0, DistanceToExit(i) - config_.exit_radius_nm);
    minimum += std::max(0.0, straight_[i] - config_.exit_radius_nm);
  }
  return minimum > 0 ? flown / minimum - 1.0 : 0.0;
}

}  // namespace atcsim

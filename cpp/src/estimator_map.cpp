#include "hsr/estimator_map.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace hsr {
namespace {

constexpr double kInfD = std::numeric_limits<double>::infinity();
constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr double kNaND = std::numeric_limits<double>::quiet_NaN();
// A cell's hit point is the mean of its first this many hits, then a running mean in which
// each new hit weighs 1 / this.
constexpr std::int32_t kHitMemory = 16;
// Beyond this distance from where the map began (m), the map restarts at the origin: the
// cell indices stay far from overflow whatever the motions.
constexpr double kMaxOdometry = 1e6;

[[noreturn]] void bad(const char* field, const std::string& what) {
  std::ostringstream os;
  os << field << " must be " << what;
  throw std::invalid_argument(os.str());
}

bool positive_finite(double v) { return std::isfinite(v) && v > 0; }

float probability(float logodds) { return 1.0f / (1.0f + std::exp(-logodds)); }

std::int64_t floor_div(double v, double cell) {
  return static_cast<std::int64_t>(std::floor(v / cell));
}

std::int64_t mod(std::int64_t a, std::int64_t n) {
  const std::int64_t r = a % n;
  return r < 0 ? r + n : r;
}

// Visits the cells a ray from (ox, oy) along the unit direction (dx, dy) crosses, in order
// (Amanatides & Woo): visit(ix, iy, index, t_entry, t_exit) returns false to stop; index is
// the cell's place in a side x side toroidal grid, kept incrementally (no division per
// cell). Stops after the cell the ray leaves at or beyond t_max.
template <typename Visit>
void walk(double ox, double oy, double dx, double dy, double cell, std::int64_t side, double t_max,
          Visit&& visit) {
  std::int64_t ix = floor_div(ox, cell), iy = floor_div(oy, cell);
  std::int64_t mx = mod(ix, side), my = mod(iy, side);
  const std::int64_t sx = dx > 0 ? 1 : -1, sy = dy > 0 ? 1 : -1;
  double tx = dx > 0 ? ((ix + 1) * cell - ox) / dx : dx < 0 ? (ix * cell - ox) / dx : kInfD;
  double ty = dy > 0 ? ((iy + 1) * cell - oy) / dy : dy < 0 ? (iy * cell - oy) / dy : kInfD;
  const double ddx = dx != 0 ? cell / std::abs(dx) : kInfD;
  const double ddy = dy != 0 ? cell / std::abs(dy) : kInfD;
  double t = 0.0;
  for (;;) {
    const double t_exit = std::min(tx, ty);
    if (!visit(ix, iy, mx * side + my, t, t_exit) || t_exit >= t_max) return;
    t = t_exit;
    if (tx < ty) {
      ix += sx;
      mx += sx;
      mx = mx == side ? 0 : mx < 0 ? side - 1 : mx;
      tx += ddx;
    } else {
      iy += sy;
      my += sy;
      my = my == side ? 0 : my < 0 ? side - 1 : my;
      ty += ddy;
    }
  }
}

}  // namespace

void MapConfig::validate(const PlannerSpec& band) const {
  if (!positive_finite(cell_size)) bad("cell_size", "finite and > 0 (m)");
  if (!positive_finite(window) || window < cell_size) bad("window", "finite and >= cell_size (m)");
  if (window / cell_size > kMaxHalfCells)
    bad("window", "at most " + std::to_string(kMaxHalfCells) + " times cell_size");
  if (max_age < 0) bad("max_age", ">= 0 (steps)");
  if (!positive_finite(hit)) bad("hit", "finite and > 0 (log-odds)");
  if (!(std::isfinite(miss) && miss < 0)) bad("miss", "finite and < 0 (log-odds)");
  if (!positive_finite(clamp)) bad("clamp", "finite and > 0 (log-odds)");
  if (!(std::isfinite(occupied) && occupied > 0 && occupied <= clamp))
    bad("occupied", "in (0, clamp] (log-odds)");
  if (!(std::isfinite(free) && free < 0 && free >= -clamp))
    bad("free", "in [-clamp, 0) (log-odds)");
  if (!(std::isfinite(max_unknown) && max_unknown >= 0)) bad("max_unknown", "finite and >= 0 (m)");
  if (!positive_finite(jump_distance)) bad("jump_distance", "finite and > 0 (m)");
  if (!positive_finite(jump_angle)) bad("jump_angle", "finite and > 0 (rad)");
  if (!(std::isfinite(robot_radius) && robot_radius >= 0))
    bad("robot_radius", "finite and >= 0 (m)");
  if (!(std::isfinite(free_space_margin) && free_space_margin >= 0))
    bad("free_space_margin", "finite and >= 0 (m)");
  check_prior(prior, band);
}

MapEstimator::MapEstimator(const Layout& layout, const MapConfig& config)
    : Estimator(layout, config.prior), config_(config) {
  config.validate(layout.planner());
  half_ = static_cast<std::int64_t>(std::ceil(config.window / config.cell_size - 1e-9));
  side_ = 2 * half_ + 1;
  confidence_.assign(layout.n_total(), 0.0f);
  const Eigen::VectorXd& phi = layout.slot_angles();
  for (int s = 0; s < layout.n_total(); ++s) {
    slot_cos_.push_back(std::cos(phi[s]));
    slot_sin_.push_back(std::sin(phi[s]));
  }
}

void MapEstimator::forget() { epoch_ = step_ + 1; }

void MapEstimator::restart() {
  forget();
  x_ = y_ = theta_ = 0.0;
  cx_ = cy_ = 0;
}

void MapEstimator::reset() {
  restart();
  pending_.clear();
  std::fill(confidence_.begin(), confidence_.end(), 0.0f);
}

bool MapEstimator::valid(const Cell& c) const {
  return c.stamp >= epoch_ && step_ - c.stamp <= config_.max_age;
}

bool MapEstimator::inside(std::int64_t ix, std::int64_t iy) const {
  return std::abs(ix - cx_) <= half_ && std::abs(iy - cy_) <= half_;
}

void MapEstimator::clear_column(std::int64_t ix) {
  Cell* col = &grid_[mod(ix, side_) * side_];
  for (std::int64_t j = 0; j < side_; ++j) col[j].stamp = 0;
}

void MapEstimator::clear_row(std::int64_t iy) {
  const std::int64_t j = mod(iy, side_);
  for (std::int64_t i = 0; i < side_; ++i) grid_[i * side_ + j].stamp = 0;
}

void MapEstimator::observe(const double* angles, const float* ranges, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(angles[i])) bad("angles", "finite");
  for (int i = 0; i < n; ++i) pending_.push_back({angles[i], ranges[i]});
}

void MapEstimator::move(const Motion& m) {
  // The motion is in the previous robot frame: rotate it into the map frame.
  const double c = std::cos(theta_), s = std::sin(theta_);
  x_ += c * m.dx - s * m.dy;
  y_ += s * m.dx + c * m.dy;
  theta_ = wrap_angle(theta_ + m.dtheta);
  if (std::abs(x_) > kMaxOdometry || std::abs(y_) > kMaxOdometry) {
    restart();
    return;
  }
  // Scroll the window: the columns and rows it leaves are forgotten.
  const std::int64_t ncx = floor_div(x_, config_.cell_size);
  const std::int64_t ncy = floor_div(y_, config_.cell_size);
  if (std::abs(ncx - cx_) >= side_ || std::abs(ncy - cy_) >= side_) {
    forget();  // it left everything
  } else {
    for (std::int64_t i = cx_ - half_; i < ncx - half_; ++i) clear_column(i);
    for (std::int64_t i = ncx + half_ + 1; i <= cx_ + half_; ++i) clear_column(i);
    for (std::int64_t j = cy_ - half_; j < ncy - half_; ++j) clear_row(j);
    for (std::int64_t j = ncy + half_ + 1; j <= cy_ + half_; ++j) clear_row(j);
  }
  cx_ = ncx;
  cy_ = ncy;
}

void MapEstimator::insert(double dx, double dy, double range, bool hit) {
  const double cs = config_.cell_size;
  const double free_until = hit ? range - config_.free_space_margin : range;
  const float clamp = static_cast<float>(config_.clamp);
  const float l_hit = static_cast<float>(config_.hit), l_miss = static_cast<float>(config_.miss);
  walk(x_, y_, dx, dy, cs, side_, range,
       [&](std::int64_t ix, std::int64_t iy, std::int64_t index, double, double t1) {
         if (!inside(ix, iy)) return false;  // the window's edge
         const bool end = t1 >= range;
         if (!end && t1 > free_until) return true;     // just in front of the surface: no update
         if (end && !hit && t1 > range) return false;  // a no-return beam's last cell: partly seen
         Cell& c = grid_[index];
         if (!valid(c)) c = Cell{};
         c.stamp = step_;
         if (end && hit) {
           c.logodds = std::min(c.logodds + l_hit, clamp);
           const std::int32_t n = std::min(c.hits + 1, kHitMemory);
           const double px = x_ + range * dx - ix * cs, py = y_ + range * dy - iy * cs;
           c.hx += static_cast<float>((px - c.hx) / n);
           c.hy += static_cast<float>((py - c.hy) / n);
           c.hits = n;
           return false;
         }
         c.logodds = std::max(c.logodds + l_miss, -clamp);
         if (c.logodds <= 0) c.hits = 0;  // no longer a surface: a new hit starts a new mean
         return !end;
       });
}

std::pair<double, float> MapEstimator::cast(double dx, double dy) const {
  const double cs = config_.cell_size;
  const double t_max = layout().planner().range_max;
  const double r0 = config_.robot_radius;
  const float occupied = static_cast<float>(config_.occupied);
  const float free = static_cast<float>(config_.free);
  double unknown = 0.0;
  // The largest log-odds of a free cell crossed (none: the ray crossed only tolerated unknown
  // ground, probability one half).
  float least_free = -std::numeric_limits<float>::infinity();
  std::pair<double, float> result{kNaND, 0.0f};
  walk(x_, y_, dx, dy, cs, side_, t_max,
       [&](std::int64_t ix, std::int64_t iy, std::int64_t index, double t0, double t1) {
         if (t1 <= r0) return true;          // under the robot
         if (!inside(ix, iy)) return false;  // the window's edge: beyond it nothing is known
         const Cell& c = grid_[index];
         if (c.logodds >= occupied && valid(c)) {
           // The range at which the ray passes the cell's surface point, within the cell.
           double t = 0.5 * (t0 + t1);
           if (c.hits > 0) {
             const double px = ix * cs + c.hx - x_, py = iy * cs + c.hy - y_;
             t = std::clamp(px * dx + py * dy, t0, t1);
           }
           result = {t, probability(c.logodds)};
           return false;
         }
         if (valid(c) && c.logodds <= free) {
           least_free = std::max(least_free, c.logodds);
         } else {
           unknown += std::min(t1, t_max) - std::max(t0, r0);
           if (unknown > config_.max_unknown) return false;
         }
         if (t1 >= t_max)  // free to the end
           result = {t_max, std::isinf(least_free) ? 0.5f : 1.0f - probability(least_free)};
         return true;
       });
  return result;
}

void MapEstimator::estimate(const Motion& m, float* out, std::uint8_t* source) {
  const Layout& L = layout();
  const int n = L.n_total();
  if (grid_.empty()) grid_.resize(static_cast<size_t>(side_ * side_));
  if (std::hypot(m.dx, m.dy) > config_.jump_distance || std::abs(m.dtheta) > config_.jump_angle)
    restart();  // an odometry jump: what the map holds is no longer where it was
  else
    move(m);
  ++step_;
  // The slots' directions in the map frame (one rotation, no trigonometry per slot).
  const double c = std::cos(theta_), sn = std::sin(theta_);
  auto direction = [&](int slot) {
    return std::pair<double, double>{c * slot_cos_[slot] - sn * slot_sin_[slot],
                                     sn * slot_cos_[slot] + c * slot_sin_[slot]};
  };
  // This frame's beams: the observed ones if any, else the measured slots.
  const PlannerSpec& band = L.planner();
  auto add = [&](std::pair<double, double> d, double r) {
    if (std::isnan(r)) return;
    r = std::clamp(r, band.range_min, band.range_max);  // -inf: range_min; +inf: range_max
    insert(d.first, d.second, r, r < band.range_max);
  };
  if (!pending_.empty()) {
    for (const Beam& b : pending_)
      add({std::cos(theta_ + b.angle), std::sin(theta_ + b.angle)}, b.range);
    pending_.clear();
  } else {
    for (int k : L.known_slots())
      if (source[k] == kMeasured) add(direction(k), out[k]);
  }
  for (int s = 0; s < n; ++s) {
    if (source[s] == kMeasured) {
      confidence_[s] = 1.0f;
      continue;
    }
    const auto [dx, dy] = direction(s);
    const auto [r, conf] = cast(dx, dy);
    confidence_[s] = std::isnan(r) ? 0.0f : conf;
    if (std::isnan(r)) continue;
    out[s] = to_band(r);
    source[s] = kMapped;
  }
}

std::vector<MapEstimator::CellView> MapEstimator::known_cells() const {
  std::vector<CellView> cells;
  if (grid_.empty()) return cells;
  const double cs = config_.cell_size;
  const double c = std::cos(theta_), s = std::sin(theta_);
  for (std::int64_t ix = cx_ - half_; ix <= cx_ + half_; ++ix) {
    for (std::int64_t iy = cy_ - half_; iy <= cy_ + half_; ++iy) {
      const Cell& cell = grid_[mod(ix, side_) * side_ + mod(iy, side_)];
      if (!valid(cell)) continue;
      const double wx = (ix + 0.5) * cs - x_, wy = (iy + 0.5) * cs - y_;
      cells.push_back({c * wx + s * wy, -s * wx + c * wy, probability(cell.logodds)});
    }
  }
  return cells;
}

}  // namespace hsr

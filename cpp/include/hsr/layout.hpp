#pragma once
// Slot layouts (paper Section III-B, eqs. 8-15): where the camera's beams go among the
// planner's n_total slots, and the angle of every slot.
#include <Eigen/Core>
#include <vector>

#include "hsr/scan_spec.hpp"

namespace hsr {

// Slot 0 is the first slot counter-clockwise of the front; slots go counter-clockwise and the
// last one is just right of the front. Slot angles are radians in (-pi, pi].
class Layout {
 public:
  enum class Kind { Paper, Aligned };

  // The paper's layout: homogenize with ScanSpec::from_fov(fov_deg); the left half of the
  // camera's beams fill slots 0.. counter-clockwise, the right half end at slot n_total-1, and
  // the N_u unknown slots share the unseen angle Gamma evenly (docs/method.md, section 3).
  // planner: the slot count and the range band; the ScanSpec is built with this band.
  static Layout paper(double fov_deg, const PlannerSpec& planner = {});
  // Slots at the laser's own angles k * 2*pi / n_total; the camera's beams are the laser's
  // beams inside its field of view, so they sit exactly where the laser's do.
  static Layout aligned(double fov_deg, const PlannerSpec& planner = {});

  Kind kind() const { return kind_; }
  double fov_deg() const { return fov_deg_; }
  const ScanSpec& scan_spec() const { return spec_; }
  // The planner's slot count and range band (scan_spec() has the same band).
  const PlannerSpec& planner() const { return planner_; }
  int n_total() const { return planner_.n_total; }
  const Eigen::VectorXd& slot_angles() const { return slot_angles_; }
  const std::vector<int>& known_slots() const { return known_; }
  const std::vector<int>& unknown_slots() const { return unknown_; }
  // slot_of_beam()[i]: the slot that homogenized beam i of scan_spec() fills.
  const std::vector<int>& slot_of_beam() const { return slot_of_beam_; }
  bool is_known(int slot) const { return known_mask_[slot]; }

  // Eq. (8): y[slot_of_beam[i]] = x[i]; NaN in the unknown slots. x has scan_spec().n_beams().
  void sort(const float* x, float* y) const;

  // The paper's quantities (eqs. 9-14), for the record and the tests.
  double c_x() const { return 0.5 * spec_.n_beams() - 1.0; }           // eq. (11)
  int n_unknown() const { return static_cast<int>(unknown_.size()); }  // eq. (9)
  double gamma() const { return gamma_; }  // eq. (14): the unseen angle, radians
  double xi() const { return xi_; }        // the spacing of the unknown slots, radians

 private:
  Layout(Kind kind, double fov_deg, const PlannerSpec& planner, const ScanSpec& spec)
      : kind_(kind), fov_deg_(fov_deg), planner_(planner), spec_(spec) {}
  void finish();

  Kind kind_;
  double fov_deg_;
  PlannerSpec planner_;
  ScanSpec spec_;
  Eigen::VectorXd slot_angles_;
  std::vector<int> known_, unknown_, slot_of_beam_;
  std::vector<bool> known_mask_;
  double gamma_ = 0.0, xi_ = 0.0;
};

// Wraps an angle to (-pi, pi].
double wrap_angle(double a);

}  // namespace hsr

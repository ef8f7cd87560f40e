// The obstacles' closed-form signed distances (obstacles.cpp), shared by the kernels that
// measure points against them (promotion.cpp).
#pragma once

#include <nanobind/nanobind.h>

#include "numpy_out.hpp"

#include <array>
#include <cstddef>
#include <vector>

namespace smoothik {

enum ObstacleKind : int { kSphere = 0, kCapsule = 1, kCylinder = 2, kHalfSpace = 3 };

// The parameters of one obstacle, as its kind's `pack` gives them:
//   sphere    centre (0-2), radius (3), fallback normal (4-6)
//   capsule   a (0-2), axis b - a (3-5), 1/|b - a|² (6; 0 for a point), radius (7), perp (8-10)
//   cylinder  centre (0-2), unit axis (3-5), radius (6), half length (7), perp (8-10)
//   halfspace unit normal (0-2), offset (3)
constexpr size_t kObstacleParams = 11;
using ObstacleParams = std::array<double, kObstacleParams>;

// Signed distance [m] of the point p to an obstacle and the unit normal n from it toward p.
double obstacle_distance(int kind, const ObstacleParams& params, const double p[3], double n[3]);

// K obstacles of any mix of kinds (smoothik.geometry.ObstacleBatch on the compiled core).
class ObstacleKernel {
 public:
  ObstacleKernel(const IndexIn& kinds, const In2& params);

  size_t size() const { return kinds_.size(); }

  // Signed distance [m] of the point p to obstacle j and the unit normal from it toward p.
  double distance_to(size_t j, const double p[3], double n[3]) const {
    return obstacle_distance(kinds_[j], params_[j], p, n);
  }

  nanobind::tuple observe_spheres(nanobind::handle placements, const IndexIn& frames,
                                  const In2& centres_local, const In1& radii,
                                  nanobind::handle rows, size_t n_rows) const;

  nanobind::tuple distances(const In2& centres, nanobind::handle radii) const;

 private:
  std::vector<int> kinds_;
  std::vector<ObstacleParams> params_;
};

}  // namespace smoothik

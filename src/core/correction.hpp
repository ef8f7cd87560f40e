// One point's displacement corrected against K obstacles (correction.cpp), for the compiled
// kernels that correct points themselves (promotion.cpp) as well as for its Python binding.
#pragma once

#include <cstddef>

namespace smoothik {

enum ViscosityLaw : int { kLinearLaw = 0, kSmoothstepLaw = 1 };
// What a correction found: free (no obstacle acts), zone, hard; or that the "bounded" overlap
// rule's safety projection (a QP, the Python reference's) is needed.
enum CorrectionState : int { kNeedsProjection = -1, kFree = 0, kZone = 1, kHard = 2 };

// smoothik.correction.correct_checked for a built-in law: `delta` (3,) [m], the distances
// before and after it `start_distance`, `end_distance` (K,) [m], the unit normals at its end
// `end_normal` (K, 3, row-major), the zones' thickness `zone` (K,) [m].  Writes the corrected
// displacement `out` (3,), the viscosities `eta` (K,) and the closest acting obstacle
// `closest` (-1 when free).  `paper`: the paper's overlap rule (no safety check).
CorrectionState correct_point_into(const double delta[3], const double* start_distance,
                                   const double* end_distance, const double* end_normal,
                                   const double* zone, size_t k, int law, bool hard_only,
                                   bool paper, double out[3], double* eta, int& closest);

}  // namespace smoothik

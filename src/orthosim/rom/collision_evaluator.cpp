// The ROM simulation's pose evaluator backed by the collision engine. Kept in its own file so
// that everything else in rom/ can be exercised with analytic evaluators.
#include "orthosim/rom/joint.hpp"

namespace orthosim::rom {

collision::CollisionResult CollisionEvaluator::evaluate(const Eigen::Isometry3d& pelvis_from_femur,
                                                        const collision::CollisionRequest& request) const {
  return collision::collide(*pelvis_, *femur_, pelvis_from_femur, request);
}

}  // namespace orthosim::rom

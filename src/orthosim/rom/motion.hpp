#pragma once
// Hip movements as one-parameter paths of joint angles (§5.2, Fig. 5-11). A motion maps its
// parameter s (degrees, s = 0 the start pose) to clinical joint angles (anatomy/frames.hpp), and
// the ROM search walks s from 0 to the motion's limit.
//
// The six movements of §5.2 from neutral: flexion and extension about X, adduction and abduction
// about Y, external and internal rotation in 90° of flexion (flexion 90° about X, then rotation
// about the femoral long axis — the clinical definition; the dissertation's text says "Z-axis",
// which for the flexed femur is its own long axis z, not the pelvic Z). Also `fadir` (flexion
// 90°, adduction 15°, then internal rotation: the FADIR test) and arbitrary keyframe paths.
#include <string>
#include <vector>

#include "orthosim/anatomy/frames.hpp"

namespace orthosim::rom {

using anatomy::JointAngles;

struct Motion {
  std::string name;
  /// Start pose (s = 0) and the joint-angle change per degree of s. Built-in motions are linear
  /// in s; keyframe paths are piecewise linear (keyframes below).
  JointAngles start;
  JointAngles direction;
  /// Piecewise-linear path: when not empty, s is the arc length (degrees, Euclidean in angle
  /// space) along the keyframes and `start`/`direction` are unused.
  std::vector<JointAngles> keyframes;
  double limit_deg = 180.0;  ///< the search stops here and reports "no impingement"

  /// Joint angles at parameter s (degrees).
  JointAngles at(double s_deg) const;
  /// Total length of a keyframe path (degrees); +inf for linear motions.
  double path_length_deg() const;
};

/// The names of the six §5.2 movements, in Table 5-5 order.
const std::vector<std::string>& six_movement_names();

/// flexion, extension, adduction, abduction, er90, ir90, fadir. InputError(source) otherwise.
Motion builtin_motion(const std::string& name, const std::string& source = "--motions");

/// A path through the keyframes (at least two, all finite: InputError(source) otherwise); the
/// limit is the path length.
Motion keyframe_motion(const std::string& name, const std::vector<JointAngles>& keyframes,
                       const std::string& source);

/// Parses a keyframe path: {"name": "...", "keyframes": [{"flexion": f, "abduction": a,
/// "rotation": r}, ...]} or [[f, a, r], ...]. Angles in degrees. NaN/missing values are an
/// InputError naming `source` and the keyframe.
Motion parse_keyframe_path_json(const std::string& text, const std::string& source);

}  // namespace orthosim::rom

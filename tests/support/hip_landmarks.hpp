#pragma once
// The hand-made landmarks of a left hip that the frame and ROM tests share (mm, CT-like axes: X
// to the patient's left, Y posterior, Z superior), and its right-hand mirror.
#include <Eigen/Core>

#include "orthosim/anatomy/landmarks.hpp"

namespace orthosim::test {

/// Both ASIS and pubic tubercles, the hip centre HC at (85, 5, −20), the femoral head centre
/// `fhc` (HC by default; a test that must tell them apart moves it) and both epicondyles.
/// Source "hip.mrk.json".
inline anatomy::Landmarks left_hip_landmarks(const Eigen::Vector3d& fhc = {85, 5, -20}) {
  anatomy::Landmarks l;
  l.set_source("hip.mrk.json");
  l.add("ASIS_L", {120, -20, 40});
  l.add("ASIS_R", {-120, -20, 40});
  l.add("PT_L", {25, -25, -60});
  l.add("PT_R", {-25, -25, -60});
  l.add("HC", {85, 5, -20});
  l.add("FHC", fhc);
  l.add("FE_MED", {60, 10, -440});
  l.add("FE_LAT", {140, 10, -440});
  return l;
}

/// The right hip: mirror image through x = 0, left/right names swapped (anatomy::mirrored_x).
inline anatomy::Landmarks mirrored(const anatomy::Landmarks& landmarks) { return anatomy::mirrored_x(landmarks); }

}  // namespace orthosim::test

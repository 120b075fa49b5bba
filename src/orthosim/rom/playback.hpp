#pragma once
// Tracked-pose playback (§5.2, eqs. 5-2, 5-3): the optical tracker reports, per frame,
// camera_from_pelvis_tracker and camera_from_femur_tracker; the two bone registrations give
// pelvis_tracker_from_pelvis and femur_tracker_from_femur. Then
//   pelvis_from_femur = pelvis_tracker_from_pelvis⁻¹ · camera_from_pelvis_tracker⁻¹
//                       · camera_from_femur_tracker · femur_tracker_from_femur,
// which is eq. 5-3 read right to left (the dissertation's T_{A-To-B} is our b_from_a).
// Each frame is reported as joint angles in the anatomical frames, impinging yes/no and the
// minimum distance: how the dissertation's sawbone verification was done (Table 5-5).
#include <string>
#include <vector>

#include "orthosim/rom/joint.hpp"

namespace orthosim::rom {

struct TrackedFrame {
  std::string id;  ///< the frame column as written
  Eigen::Isometry3d camera_from_pelvis_tracker = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d camera_from_femur_tracker = Eigen::Isometry3d::Identity();
};

/// Tracking CSV with a header row naming the columns:
///   frame,pelvis_qw,pelvis_qx,pelvis_qy,pelvis_qz,pelvis_tx,pelvis_ty,pelvis_tz,
///         femur_qw,femur_qx,femur_qy,femur_qz,femur_tx,femur_ty,femur_tz
/// (the quaternion + translation in mm form that NDI trackers report; quaternions are
/// normalised, a zero or non-finite one is an error), in any column order.
std::vector<TrackedFrame> parse_tracking_csv(const std::string& text, const std::string& source);
std::string tracking_csv(const std::vector<TrackedFrame>& frames);  ///< the same format

struct Registration {
  Eigen::Isometry3d pelvis_tracker_from_pelvis = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d femur_tracker_from_femur = Eigen::Isometry3d::Identity();
};

/// {"pelvis_tracker_from_pelvis": 4×4, "femur_tracker_from_femur": 4×4} (row-major, mm); the
/// inverses "pelvis_from_pelvis_tracker" / "femur_from_femur_tracker" are accepted instead.
Registration parse_registration_json(const std::string& text, const std::string& source);
std::string registration_json(const Registration& registration);

/// eqs. 5-2/5-3.
Eigen::Isometry3d pelvis_from_femur(const TrackedFrame& frame, const Registration& registration);

struct PlaybackFrame {
  std::string id;
  JointAngles angles;
  Eigen::Vector3d centre_translation_mm = Eigen::Vector3d::Zero();  ///< FHC − HC, pelvic frame
  bool impinging = false;
  double min_distance_mm = 0;
};

/// Replays every frame (in parallel; each frame independent, results in input order).
std::vector<PlaybackFrame> play_back(const JointModel& model, const std::vector<TrackedFrame>& frames,
                                     const Registration& registration, const RomOptions& options);

/// playback.csv: frame, flexion, abduction, rotation, FHC−HC (x, y, z), impinging, distance.
std::string playback_csv(const std::vector<PlaybackFrame>& frames);

}  // namespace orthosim::rom

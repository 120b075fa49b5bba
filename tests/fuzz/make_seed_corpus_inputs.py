#!/usr/bin/env python3
"""Hand-made seeds for the fuzz targets of the session, study and tracking inputs (issue 10):
us_session, us_session_csv, study, pivot_poses, tracking_csv, playback_registration, keyframe_path. Small valid
files plus one file per kind of defect the readers must refuse. The simulator's own outputs
(`orthosim simulate us-session ... --no-a-lines --csv`, a trimmed A-line session,
`simulate pivot-poses`, examples/chapter4.json) were copied in as sim_* / example_* files."""
import json
import os

HERE = os.path.dirname(os.path.abspath(__file__))
CORPUS = os.path.join(HERE, "corpus")


def put(target, name, data):
    os.makedirs(os.path.join(CORPUS, target), exist_ok=True)
    with open(os.path.join(CORPUS, target, name), "w") as f:
        f.write(data if isinstance(data, str) else json.dumps(data))


I4 = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
POSE = [[0, -1, 0, 10.5], [1, 0, 0, -3], [0, 0, 1, -1200], [0, 0, 0, 1]]

# --- us_session (JSON) -------------------------------------------------------------------
base = {"schema": "orthosim.us_session/1", "speed_of_sound_m_per_s": 1450.0, "sphere_radius_mm": 25.35,
        "cmm_offset_mm": [-27, 0, -202], "sphere_centre_mm": [0, 0, -1000],
        "frames": [{"camera_from_marker": POSE, "distance_mm": 12.5}]}
put("us_session", "hand_min_distance", base)
aline = dict(base)
aline["a_line"] = {"sampling_rate_mhz": 50, "bits": 8, "baseline": 128, "carrier_mhz": 10, "threshold": 20,
                   "envelope": "analytic", "window_start": 2, "window_width": 20}
aline["frames"] = [{"camera_from_marker": POSE, "samples": [128] * 8 + [200, 40, 250, 10, 220, 60] + [128] * 10,
                    "window_start": 1, "window_width": 22}]
put("us_session", "hand_aline", aline)
put("us_session", "hand_number_overflow", '{"speed_of_sound_m_per_s": 1e400, "sphere_radius_mm": 25, "frames": []}')
put("us_session", "hand_duplicate_key", '{"speed_of_sound_m_per_s": 1450, "speed_of_sound_m_per_s": 1500, '
                                        '"sphere_radius_mm": 25, "frames": []}')
put("us_session", "hand_nan_literal", '{"speed_of_sound_m_per_s": NaN, "sphere_radius_mm": 25, "frames": []}')
put("us_session", "hand_wrong_types", '{"speed_of_sound_m_per_s": "1450", "sphere_radius_mm": [25], "frames": {}}')
put("us_session", "hand_huge_window", json.dumps(dict(aline, a_line=dict(aline["a_line"], window_start=1e12,
                                                                           window_width=1e12))))
put("us_session", "hand_both", json.dumps(dict(base, frames=[{"camera_from_marker": POSE, "distance_mm": 3,
                                                              "samples": [1, 2]}])))
put("us_session", "hand_not_rigid", json.dumps(dict(base, frames=[{"camera_from_marker": [[2, 0, 0, 0], [0, 1, 0, 0],
                                                                                          [0, 0, 1, 0], [0, 0, 0, 1]],
                                                                   "distance_mm": 3}])))
put("us_session", "hand_bits_range", json.dumps(dict(aline, a_line=dict(aline["a_line"], bits=25))))

# --- us_session_csv --------------------------------------------------------------------------
row = ",".join(str(v) for r in POSE for v in r)
put("us_session_csv", "hand_one_frame", "m00,m01,m02,m03,m10,m11,m12,m13,m20,m21,m22,m23,m30,m31,m32,m33,d\n"
                                        + row + ",12.5\n")
put("us_session_csv", "hand_nan_distance", row + ",nan\n")
put("us_session_csv", "hand_16_numbers", row + "\n# comment\n")
put("us_session_csv", "hand_huge", row.replace("10.5", "1e30") + ",1e30\n" + row + ",1e-310\n")
put("us_session_csv", "hand_header_only", "a,b,c\n")

# --- study -----------------------------------------------------------------------------------
put("study", "hand_min", {"experiments": [{"regions": "direct,lateral", "points": 10, "mc": 2}]})
put("study", "hand_pattern", {"model": "femur.stl", "landmarks": "lm.csv", "targets": "t.mrk.json",
                              "roi_z": [-100, 40], "defaults": {"seed": 7, "pattern_seed": 3, "accelerate": True},
                              "experiments": [{"group": "g", "name": "n", "pattern": "p.csv", "delta": 2,
                                               "theta": 1.5, "icp_max_iterations": 30, "icp_rms_change": 1e-4}]})
put("study", "hand_mc_huge", {"experiments": [{"regions": ["direct"], "mc": 1e30}]})
put("study", "hand_points_huge", {"experiments": [{"regions": ["direct"], "points": 1e12}]})
put("study", "hand_seed_string", {"defaults": {"pattern_seed": "one"}, "experiments": [{"regions": ["direct"]}]})
put("study", "hand_group_number", {"experiments": [{"group": 5, "regions": ["direct"]}]})
put("study", "hand_empty", {"experiments": []})
put("study", "hand_duplicate", '{"experiments": [{"regions": ["direct"], "mc": 1, "mc": 100}]}')
put("study", "hand_bad_region", {"experiments": [{"regions": ["dorsal"]}]})

# --- pivot_poses -------------------------------------------------------------------------------
put("pivot_poses", "hand_four", "\n".join(" ".join(str(v) for r in m for v in r) for m in
                                          (I4, POSE, [[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]],
                                           [[0, 0, 1, 0], [0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 0, 1]])) + "\n")
put("pivot_poses", "hand_nan", "m00\n" + row.replace("10.5", "nan") + "\n")
put("pivot_poses", "hand_short_row", "1,0,0,0,0,1,0,0\n")
put("pivot_poses", "hand_same_pose", (row + "\n") * 5)

# --- tracking_csv ------------------------------------------------------------------------------
cols = ["frame"] + ["%s_%s" % (b, p) for b in ("pelvis", "femur") for p in ("qw", "qx", "qy", "qz", "tx", "ty", "tz")]
put("tracking_csv", "hand_two_frames", ",".join(cols) + "\n0,1,0,0,0,0,0,-1000,0.7071,0.7071,0,0,5,-20,-1100\n"
                                       "# note\n1,1,0,0,0,1,2,-1000,1,0,0,0,5,-20,-1090\n")
put("tracking_csv", "hand_zero_quaternion", ",".join(cols) + "\n0,0,0,0,0,0,0,0,1,0,0,0,0,0,0\n")
put("tracking_csv", "hand_missing_column", ",".join(cols[:-1]) + "\n0,1,0,0,0,0,0,0,1,0,0,0,0,0\n")
put("tracking_csv", "hand_inf", ",".join(cols) + "\n0,1,0,0,0,inf,0,0,1,0,0,0,1e308,1e308,1e308\n")
put("tracking_csv", "hand_short", ",".join(cols) + "\n0,1,0\n")

# --- playback_registration ----------------------------------------------------------------------
put("playback_registration", "hand_forward", {"pelvis_tracker_from_pelvis": POSE, "femur_tracker_from_femur": I4})
put("playback_registration", "hand_inverse", {"pelvis_from_pelvis_tracker": I4, "femur_from_femur_tracker": POSE})
put("playback_registration", "hand_missing", {"pelvis_tracker_from_pelvis": POSE})
put("playback_registration", "hand_overflow", '{"pelvis_tracker_from_pelvis": [[1e400]]}')
put("playback_registration", "hand_not_object", "[1, 2, 3]")

# --- keyframe_path (`orthosim rom --path`) -------------------------------------------------------
put("keyframe_path", "hand_object", {"name": "squat", "keyframes": [{"flexion": 0}, {"flexion": 90, "rotation": 10},
                                                                     {"flexion": 100, "abduction": -15}]})
put("keyframe_path", "hand_arrays", "[[0,0,0],[3,4,0]]")
put("keyframe_path", "hand_overflow", "[[0,0,0],[1e400,0,0]]")
put("keyframe_path", "hand_huge", "[[0,0,0],[1e300,0,0]]")
put("keyframe_path", "hand_nan_string", '{"keyframes": [[0,0,0],["NaN",0,0]]}')
put("keyframe_path", "hand_one", "[[0,0,0]]")
put("keyframe_path", "hand_duplicate", '{"keyframes": [[0,0,0],[1,0,0]], "keyframes": [[0,0,0],[0,0,0]]}')

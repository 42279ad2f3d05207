# valve_turn's quarter turn of V-101, with the approach replayed from an offline-programming
# tool's export: paths/v101_curved_guide.csv, a curved guide from the stand-off that swings
# 60 mm to the side and joins the valve's axis 40 mm short of the mouth (V-101's frame, with
# times). Each dive the path is mapped with the base estimate, solved by IK, re-timed within the
# arm's limits and collision-checked like any other segment; the tool re-localises on it.
name: valve_curved_guide
description: Class-4 valve V-101, a quarter turn, approached along a curved guide path (CSV).
tool: torque_tool
poses:
  standoff: {frame: V-101, xyz_m: [0.0, 0.0, 0.20], rpy_deg: [180.0, 0.0, 0.0]}
  seated: {frame: V-101, xyz_m: [0.0, 0.0, -0.110], rpy_deg: [180.0, 0.0, 0.0]}
segments:
  - {type: joint_move, to: standoff, speed_scale: 0.5, checkpoint: true}
  - {type: path, frame: V-101, file: paths/v101_curved_guide.csv, track_period_s: 0.6}
  - {type: line, to: seated, speed_m_s: 0.025, accel_m_s2: 0.5, jerk_m_s3: 5.0,
     track_period_s: 0.6}
  - {type: turn, angle_deg: 90.0, speed_deg_s: 60.0, track_period_s: 0.6}
success: {kind: valve, interface: V-101, angle_deg: 90.0}

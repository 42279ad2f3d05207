# Close V-12 a quarter turn, then open V-13 a quarter turn, with one class-4 torque tool
# (run on envs/subsea_panel_manifold.yaml). Each step is the shipped valve_turn program at its
# valve: stand off and re-localise, approach, go in, turn. Step 1 then backs the tool out along
# the valve's axis, still turned (rpy yaw = the turn), so that the valve keeps its new position.
# Positive turns are counter-clockwise seen from the ROV: closing is clockwise, negative.
name: valves_v12_v13
description: Close V-12, then open V-13 (quarter turns), one torque tool.
tool: torque_tool
poses:
  standoff_12: {frame: V-12, xyz_m: [0.0, 0.0, 0.20], rpy_deg: [180.0, 0.0, 0.0]}
  mouth_12: {frame: V-12, xyz_m: [0.0, 0.0, 0.04], rpy_deg: [180.0, 0.0, 0.0]}
  seated_12: {frame: V-12, xyz_m: [0.0, 0.0, -0.110], rpy_deg: [180.0, 0.0, 0.0]}
  clear_12: {frame: V-12, xyz_m: [0.0, 0.0, 0.20], rpy_deg: [180.0, 0.0, -90.0]}
  standoff_13: {frame: V-13, xyz_m: [0.0, 0.0, 0.20], rpy_deg: [180.0, 0.0, 0.0]}
  mouth_13: {frame: V-13, xyz_m: [0.0, 0.0, 0.04], rpy_deg: [180.0, 0.0, 0.0]}
  seated_13: {frame: V-13, xyz_m: [0.0, 0.0, -0.110], rpy_deg: [180.0, 0.0, 0.0]}
steps:
  - name: close V-12
    success: {kind: valve, interface: V-12, angle_deg: -90.0}
    segments:
      - {type: joint_move, to: standoff_12, speed_scale: 0.5, checkpoint: true}
      - {type: line, to: mouth_12, speed_m_s: 0.1, accel_m_s2: 0.5, jerk_m_s3: 5.0,
         relocalise_at_m: [0.05, 0.125], track_period_s: 0.6}
      - {type: line, to: seated_12, speed_m_s: 0.025, accel_m_s2: 0.5, jerk_m_s3: 5.0,
         track_period_s: 0.6}
      - {type: turn, angle_deg: -90.0, speed_deg_s: 60.0, track_period_s: 0.6}
      - {type: line, to: clear_12, speed_m_s: 0.05, accel_m_s2: 0.5, jerk_m_s3: 5.0,
         track_period_s: 0.6}
  - name: open V-13
    success: {kind: valve, interface: V-13, angle_deg: 90.0}
    segments:
      - {type: joint_move, to: standoff_13, speed_scale: 0.5, checkpoint: true}
      - {type: line, to: mouth_13, speed_m_s: 0.1, accel_m_s2: 0.5, jerk_m_s3: 5.0,
         relocalise_at_m: [0.05, 0.125], track_period_s: 0.6}
      - {type: line, to: seated_13, speed_m_s: 0.025, accel_m_s2: 0.5, jerk_m_s3: 5.0,
         track_period_s: 0.6}
      - {type: turn, angle_deg: 90.0, speed_deg_s: 60.0, track_period_s: 0.6}

# Open valve V-101 a quarter turn with the class-4 torque tool: stand off 200 mm in front of
# the bucket, re-localise, line the slot up with the paddle 50 mm out, drop over the paddle (its
# base is 120 mm down), turn 90 deg.
name: valve_turn
description: Class-4 rotary valve V-101, a quarter turn (ISO 13628-8 style bucket).
tool: torque_tool
poses:
  standoff: {frame: V-101, xyz_m: [0.0, 0.0, 0.20], rpy_deg: [180.0, 0.0, 0.0]}
  pre_engage: {frame: V-101, xyz_m: [0.0, 0.0, 0.05], rpy_deg: [180.0, 0.0, 0.0]}
  seated: {frame: V-101, xyz_m: [0.0, 0.0, -0.117], rpy_deg: [180.0, 0.0, 0.0]}
segments:
  - {type: joint_move, to: standoff, speed_scale: 0.5, checkpoint: true}
  - {type: line, to: pre_engage, speed_m_s: 0.05}
  - {type: line, to: seated, speed_m_s: 0.01}
  - {type: turn, angle_deg: 90.0, speed_deg_s: 8.0}
success: {kind: valve, interface: V-101, angle_deg: 90.0}

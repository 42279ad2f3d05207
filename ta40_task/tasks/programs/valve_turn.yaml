# Open valve V-101 a quarter turn with the class-4 torque tool: stand off 200 mm in front of
# the bucket and re-localise; then go straight in, re-localising on the way (100 mm and 30 mm
# short of the mouth, then 20 mm and 60 mm inside, before the nose enters the guide bore), drop
# the slot over the paddle (its base is 120 mm down) and turn 90 deg.
name: valve_turn
description: Class-4 rotary valve V-101, a quarter turn (ISO 13628-8 style bucket).
tool: torque_tool
poses:
  standoff: {frame: V-101, xyz_m: [0.0, 0.0, 0.20], rpy_deg: [180.0, 0.0, 0.0]}
  seated: {frame: V-101, xyz_m: [0.0, 0.0, -0.117], rpy_deg: [180.0, 0.0, 0.0]}
segments:
  - {type: joint_move, to: standoff, speed_scale: 0.5, checkpoint: true}
  - {type: line, to: seated, speed_m_s: 0.1, accel_m_s2: 0.5, jerk_m_s3: 5.0,
     relocalise_at_m: [0.10, 0.17, 0.22, 0.26]}
  - {type: turn, angle_deg: 90.0, speed_deg_s: 30.0}
success: {kind: valve, interface: V-101, angle_deg: 90.0}

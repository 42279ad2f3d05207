# Open valve V-101 a quarter turn with the class-4 torque tool:
# - stand off 200 mm in front of the bucket and re-localise at rest;
# - approach to 40 mm short of the mouth at 0.1 m/s, re-localising on the way 150 and 75 mm
#   out (short of the entry: see hot_stab.yaml);
# - go in slowly (25 mm/s), re-localising every 0.6 s: the conical entry catches the nose and
#   the guide bore centres the slot over the paddle (its top is 80 mm down, its base 120 mm);
#   the jaw tips stop 110 mm down, over 30 mm of the paddle, with the motor's face 10 mm clear
#   of the bucket's rim: an estimate a drift's latency old is a few millimetres off along the
#   axis, and the face pressed on the rim would drag on it through the turn;
# - turn 90 deg, re-localising every 0.6 s while engaged: the base still drifts and the float
#   must not run out of travel.
name: valve_turn
description: Class-4 rotary valve V-101, a quarter turn (ISO 13628-8 style bucket).
tool: torque_tool
poses:
  standoff: {frame: V-101, xyz_m: [0.0, 0.0, 0.20], rpy_deg: [180.0, 0.0, 0.0]}
  mouth: {frame: V-101, xyz_m: [0.0, 0.0, 0.04], rpy_deg: [180.0, 0.0, 0.0]}
  seated: {frame: V-101, xyz_m: [0.0, 0.0, -0.110], rpy_deg: [180.0, 0.0, 0.0]}
segments:
  - {type: joint_move, to: standoff, speed_scale: 0.5, checkpoint: true}
  - {type: line, to: mouth, speed_m_s: 0.1, accel_m_s2: 0.5, jerk_m_s3: 5.0,
     relocalise_at_m: [0.05, 0.125], track_period_s: 0.6}
  - {type: line, to: seated, speed_m_s: 0.025, accel_m_s2: 0.5, jerk_m_s3: 5.0,
     track_period_s: 0.6}
  - {type: turn, angle_deg: 90.0, speed_deg_s: 60.0, track_period_s: 0.6}
success: {kind: valve, interface: V-101, angle_deg: 90.0}

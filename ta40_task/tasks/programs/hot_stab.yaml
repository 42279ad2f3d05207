# Insert the hot stab into receptacle HS-1, as read off the panel drawing:
# - stand off 200 mm in front of the mouth (near enough to see the panel well, far enough to
#   see more than the receptacle) and re-localise at rest;
# - approach to 40 mm short of the mouth at 0.1 m/s, re-localising on the way 150 and 75 mm
#   out (a stereo fix takes effect about 0.75 s after its capture, a tracked one about 0.4 s:
#   processing, then a smooth correction). Stopping short of the funnel matters: the hand-over
#   to the next segment leaves about a second without a correction, in which the base can
#   drift past the funnel's 10 mm capture; in free water that costs nothing;
# - go in slowly (25 mm/s), re-localising every 0.6 s from the start, so that a fresh fix has
#   landed before the nose reaches the funnel and each correction lands before the stab is much
#   deeper: the funnel catches the nose, the fixes re-centre the flange on the bore; stop 2 mm
#   short of the bore bottom (100 mm deep) and press on 20 mm (half the float's stroke), so
#   that the float holds the stab seated while the base still drifts.
# Poses are tool (nose tip) poses in the receptacle frame: z out of the panel, so the tool's
# own z points into the bore when it is turned 180 deg about x.
name: hot_stab
description: Hot-stab insertion into HS-1 (API 17H style receptacle).
tool: hot_stab
poses:
  standoff: {frame: HS-1, xyz_m: [0.0, 0.0, 0.20], rpy_deg: [180.0, 0.0, 0.0]}
  mouth: {frame: HS-1, xyz_m: [0.0, 0.0, 0.04], rpy_deg: [180.0, 0.0, 0.0]}
  seated: {frame: HS-1, xyz_m: [0.0, 0.0, -0.098], rpy_deg: [180.0, 0.0, 0.0]}
segments:
  - {type: joint_move, to: standoff, speed_scale: 0.5, checkpoint: true}
  - {type: line, to: mouth, speed_m_s: 0.1, accel_m_s2: 0.5, jerk_m_s3: 5.0,
     relocalise_at_m: [0.05, 0.125], track_period_s: 0.6}
  - {type: line, to: seated, speed_m_s: 0.025, accel_m_s2: 0.5, jerk_m_s3: 5.0, press_m: 0.020,
     track_period_s: 0.6}
success: {kind: hot_stab, interface: HS-1}

# Insert the hot stab into receptacle HS-1, as read off the panel drawing: stand off 200 mm in
# front of the mouth (near enough to see the panel well, far enough to see more than the
# receptacle) and re-localise; then go straight in, re-localising on the way (100 mm and 30 mm
# short of the mouth, and 20 mm inside the funnel), to 2 mm short of the bore bottom (100 mm
# deep), and press on 12 mm so that the tool's float holds the stab seated.
# Poses are tool (nose tip) poses in the receptacle frame: z out of the panel, so the tool's
# own z points into the bore when it is turned 180 deg about x.
name: hot_stab
description: Hot-stab insertion into HS-1 (API 17H style receptacle).
tool: hot_stab
poses:
  standoff: {frame: HS-1, xyz_m: [0.0, 0.0, 0.20], rpy_deg: [180.0, 0.0, 0.0]}
  seated: {frame: HS-1, xyz_m: [0.0, 0.0, -0.098], rpy_deg: [180.0, 0.0, 0.0]}
segments:
  - {type: joint_move, to: standoff, speed_scale: 0.5, checkpoint: true}
  - {type: line, to: seated, speed_m_s: 0.1, accel_m_s2: 0.5, jerk_m_s3: 5.0, press_m: 0.012,
     relocalise_at_m: [0.10, 0.17, 0.22]}
success: {kind: hot_stab, interface: HS-1}

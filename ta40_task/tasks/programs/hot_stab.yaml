# Insert the hot stab into receptacle HS-1, as read off the panel drawing: line up 60 mm in
# front of the mouth, re-localise, go in 97 mm (the bore is 100 mm deep), come back out.
# Poses are tool (nose tip) poses in the receptacle frame: z out of the panel, so the tool's
# own z points into the bore when it is turned 180 deg about x.
name: hot_stab
description: Hot-stab insertion into HS-1 (API 17H style receptacle).
tool: hot_stab
poses:
  pre_insert: {frame: HS-1, xyz_m: [0.0, 0.0, 0.06], rpy_deg: [180.0, 0.0, 0.0]}
  seated: {frame: HS-1, xyz_m: [0.0, 0.0, -0.097], rpy_deg: [180.0, 0.0, 0.0]}
segments:
  - {type: joint_move, to: pre_insert, speed_scale: 0.5, checkpoint: true}
  - {type: line, to: seated, speed_m_s: 0.02}
success: {kind: hot_stab, interface: HS-1}

# Insert the hot stab into receptacle HS-1, as read off the panel drawing: stand off 200 mm in
# front of the mouth (near enough to see the panel well, far enough to see more than the
# receptacle), re-localise, line up 60 mm out, go in 97 mm (the bore is 100 mm deep).
# Poses are tool (nose tip) poses in the receptacle frame: z out of the panel, so the tool's
# own z points into the bore when it is turned 180 deg about x.
name: hot_stab
description: Hot-stab insertion into HS-1 (API 17H style receptacle).
tool: hot_stab
poses:
  standoff: {frame: HS-1, xyz_m: [0.0, 0.0, 0.20], rpy_deg: [180.0, 0.0, 0.0]}
  pre_insert: {frame: HS-1, xyz_m: [0.0, 0.0, 0.06], rpy_deg: [180.0, 0.0, 0.0]}
  seated: {frame: HS-1, xyz_m: [0.0, 0.0, -0.097], rpy_deg: [180.0, 0.0, 0.0]}
segments:
  - {type: joint_move, to: standoff, speed_scale: 0.5, checkpoint: true}
  - {type: line, to: pre_insert, speed_m_s: 0.05}
  - {type: line, to: seated, speed_m_s: 0.02}
success: {kind: hot_stab, interface: HS-1}

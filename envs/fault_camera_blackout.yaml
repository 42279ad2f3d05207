# The reference site with one injected fault, camera_blackout, its onset drawn per episode over
# most of a closed-loop episode (3 to 20 s): the fault rows of the supervised-execution
# acceptance table. Sweep a field for more cases, e.g.
#   ta40 campaign --env fault_camera_blackout --task hot_stab --sweep faults.camera_blackout.start_s=5,10,15 ...
base: subsea_panel
id: FaultCameraBlackout-v0
description: "SubseaPanel-v0 with one fault: black frames from one or both cameras for 2 s."
faults:
  camera_blackout: {start_s: [3.0, 20.0], duration_s: 2.0, cameras: both}

# The reference site with one injected fault, mount_shift, its onset drawn per episode over
# most of a closed-loop episode (3 to 20 s): the fault rows of the supervised-execution
# acceptance table. Sweep a field for more cases, e.g.
#   ta40 campaign --env fault_mount_shift --task hot_stab --sweep faults.mount_shift.start_s=5,10,15 ...
base: subsea_panel
id: FaultMountShift-v0
description: "SubseaPanel-v0 with one fault: the camera mount is knocked 3 mm and 0.3 deg for good."
faults:
  mount_shift: {start_s: [3.0, 20.0], shift_mm: 3.0, rotation_deg: 0.3}

# The reference site with one injected fault, frozen_frame, its onset drawn per episode over
# most of a closed-loop episode (3 to 20 s): the fault rows of the supervised-execution
# acceptance table. Sweep a field for more cases, e.g.
#   ta40 campaign --env fault_frozen_frame --task hot_stab --sweep faults.frozen_frame.start_s=5,10,15 ...
base: subsea_panel
id: FaultFrozenFrame-v0
description: "SubseaPanel-v0 with one fault: a camera repeats an old frame for 2 s while the arm moves."
faults:
  frozen_frame: {start_s: [3.0, 20.0], duration_s: 2.0, cameras: left}

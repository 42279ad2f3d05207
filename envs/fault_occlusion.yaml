# The reference site with one injected fault, occlusion, its onset drawn per episode over
# most of a closed-loop episode (3 to 20 s): the fault rows of the supervised-execution
# acceptance table. Sweep a field for more cases, e.g.
#   ta40 campaign --env fault_occlusion --task hot_stab --sweep faults.occlusion.start_s=5,10,15 ...
base: subsea_panel
id: FaultOcclusion-v0
description: "SubseaPanel-v0 with one fault: a silt plume drifts across 30 % of both views for 3 s."
faults:
  occlusion: {start_s: [3.0, 20.0], duration_s: 3.0, cameras: both, coverage: 0.3}

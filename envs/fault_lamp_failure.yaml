# The reference site with one injected fault, lamp_failure, its onset drawn per episode over
# most of a closed-loop episode (3 to 20 s): the fault rows of the supervised-execution
# acceptance table. Sweep a field for more cases, e.g.
#   ta40 campaign --env fault_lamp_failure --task hot_stab --sweep faults.lamp_failure.start_s=5,10,15 ...
base: subsea_panel
id: FaultLampFailure-v0
description: "SubseaPanel-v0 with one fault: the port lamps fail for good: darker images, other shadows."
faults:
  lamp_failure: {start_s: [3.0, 20.0], side: port}

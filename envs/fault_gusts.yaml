# The reference site with one injected fault, gusts, its onset drawn per episode over
# most of a closed-loop episode (3 to 20 s): the fault rows of the supervised-execution
# acceptance table. Sweep a field for more cases, e.g.
#   ta40 campaign --env fault_gusts --task hot_stab --sweep faults.gusts.start_s=5,10,15 ...
base: subsea_panel
id: FaultGusts-v0
description: "SubseaPanel-v0 with one fault: 10 s of current gusts beyond station keeping: 6 a minute, 60 mm, 3 s each."
faults:
  gusts: {start_s: [3.0, 20.0], duration_s: 10.0, rate_per_min: 6.0, amplitude_mm: 60.0, gust_duration_s: 3.0}

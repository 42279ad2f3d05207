# The reference site with one injected fault, servo_degradation, its onset drawn per episode over
# most of a closed-loop episode (3 to 20 s): the fault rows of the supervised-execution
# acceptance table. Sweep a field for more cases, e.g.
#   ta40 campaign --env fault_servo_degradation --task hot_stab --sweep faults.servo_degradation.start_s=5,10,15 ...
base: subsea_panel
id: FaultServoDegradation-v0
description: "SubseaPanel-v0 with one fault: joint 1's hydraulic gain drops to 20 % for 4 s."
faults:
  servo_degradation: {start_s: [3.0, 20.0], duration_s: 4.0, joint: 1, gain_factor: 0.2}

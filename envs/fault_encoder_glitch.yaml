# The reference site with one injected fault, encoder_glitch, its onset drawn per episode over
# most of a closed-loop episode (3 to 20 s): the fault rows of the supervised-execution
# acceptance table. Sweep a field for more cases, e.g.
#   ta40 campaign --env fault_encoder_glitch --task hot_stab --sweep faults.encoder_glitch.start_s=5,10,15 ...
base: subsea_panel
id: FaultEncoderGlitch-v0
description: "SubseaPanel-v0 with one fault: joint 1's encoder jumps 0.05 rad (or sticks) for 1 s."
faults:
  encoder_glitch: {start_s: [3.0, 20.0], duration_s: 1.0, joint: 1, mode: jump, jump_rad: 0.05}

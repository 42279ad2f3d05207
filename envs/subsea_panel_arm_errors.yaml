# The reference site with an uncalibrated arm: the simulated TA-40 differs from its DH table by
# seeded generalized errors (1-3 mm and 1-3 mrad per frame), as a large hydraulic arm does.
# Controllers know only the nominal model, or one calibrated with `ta40 calibrate`.
base: subsea_panel
id: SubseaPanelArmErrors-v0
description: As SubseaPanel-v0, with a simulated arm that has true kinematic errors.
arm:
  true_errors_seed: 7

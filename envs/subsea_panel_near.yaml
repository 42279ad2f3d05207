# The reference site with the panel 5 cm nearer, 12 cm to the side and 10 cm lower: the square-on
# survey pose is out of the arm's reach here, so the survey must be planned.
base: subsea_panel
id: SubseaPanelNear-v0
description: As SubseaPanel-v0, with the panel 5 cm nearer, 12 cm to the side and 10 cm lower.
site:
  panel:
    T_world_panel: {xyz_m: [1.85, -0.12, 1.1], rpy_deg: [90.0, 0.0, -90.0]}

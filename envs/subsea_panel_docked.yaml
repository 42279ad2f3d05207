# The reference site with the vehicle docked: the docking offset, but no drift during the episode.
base: subsea_panel
id: SubseaPanelDocked-v0
description: As SubseaPanel-v0, with the ROV docked (static offset, no drift).
drift:
  profile: docked

# The reference site with a plain painted face: one coat of yellow, the frame's bolts, a few
# stencilled labels and the interfaces' markings; little texture away from them.
base: subsea_panel
id: SubseaPanelPlain-v0
description: As SubseaPanel-v0, with a plain painted face (yellow, bolts, a few stencils).
site:
  panel:
    texture: {seed: 11, px_per_mm: 2.0, grime: 0.7, style: plain}

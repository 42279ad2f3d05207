# The reference site in turbid coastal water (Jerlov 5C).
base: subsea_panel
id: SubseaPanelTurbid-v0
description: As SubseaPanel-v0, in turbid coastal water (Jerlov 5C).
water:
  type: turbid_5c
  turbidity: 1.0

# The reference site in coastal water (Jerlov 1C).
base: subsea_panel
id: SubseaPanelCoastal-v0
description: As SubseaPanel-v0, in coastal water (Jerlov 1C).
water:
  type: coastal_1c
  turbidity: 1.0

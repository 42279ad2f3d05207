# The reference site with a manifold panel: a hot stab and two class-4 valves, V-12 and V-13,
# for multi-step programs (tasks/programs/valves_v12_v13.yaml).
base: subsea_panel
id: SubseaPanelManifold-v0
description: As SubseaPanel-v0, with a hot stab and two class-4 valves (V-12, V-13).
site:
  panel:
    interfaces:
      - {name: HS-1, kind: hot_stab, center_m: [-0.3, 0.0]}
      - {name: V-12, kind: valve_class4, center_m: [0.3, 0.0],
         breakout_torque_nm: 150.0, running_torque_nm: 80.0}
      - {name: V-13, kind: valve_class4, center_m: [0.0, -0.2],
         breakout_torque_nm: 150.0, running_torque_nm: 80.0}

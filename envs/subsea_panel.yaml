# The reference site: a TA-40 on a work-class ROV docked in front of a subsea control panel,
# clear oceanic water, the vehicle station-keeping. Units are in the field names.
id: SubseaPanel-v0
description: TA-40 on a work-class ROV at a subsea control panel; clear water, station keeping.
physics:
  time_step_s: 0.004166666666666667      # 1/240 s
site:
  seafloor_z_m: -0.6
  damage_force_n: 1500.0                 # contact force that damages a receptacle or the arm
  panel:
    # Face centre; z out of the face towards the ROV, y up, x to the right seen from the ROV.
    T_world_panel: {xyz_m: [1.9, 0.0, 1.2], rpy_deg: [90.0, 0.0, -90.0]}
    size_m: [1.2, 0.8]
    thickness_m: 0.04
    texture: {seed: 11, px_per_mm: 2.0, grime: 0.7}
    interfaces:
      - {name: HS-1, kind: hot_stab, center_m: [-0.3, 0.0]}
      - {name: V-101, kind: valve_class4, center_m: [0.3, 0.0],
         breakout_torque_nm: 150.0, running_torque_nm: 80.0}
rov:
  # Nominal pose of the arm base (DH frame 0): the arm is mounted turned 40 deg to starboard so
  # that the panel lies mid-way in joint 1's -10..90 deg range.
  T_world_dock: {xyz_m: [0.0, 0.0, 1.0], rpy_deg: [0.0, 0.0, -40.0]}
  body_size_m: [2.2, 1.5, 1.3]
  T_base_body: {xyz_m: [-0.919, -0.771, -0.65], rpy_deg: [0.0, 0.0, 40.0]}
arm:
  encoder_noise_rad: 0.0001
  encoder_resolution_rad: 9.587379924285257e-05   # 16 bits per turn
  position_gain: 0.3
  velocity_gain: 1.0
cameras:
  baseline_m: 0.05
  # Left camera on the flange, above the tool, looking along it and tilted 22 deg towards it.
  T_flange_left: {xyz_m: [-0.025, -0.14, 0.10], rpy_deg: [-22.0, 0.0, 0.0]}
  left: {fx: 622.72, fy: 622.73, cx: 319.65, cy: 240.02, width_px: 640, height_px: 480}
  right: {fx: 622.00, fy: 621.91, cx: 319.85, cy: 239.64, width_px: 640, height_px: 480}
  near_m: 0.05
  far_m: 20.0
  survey_distance_m: 1.0
drift:
  profile: station_keeping
  envelope: {pos_mm: [150.0, 150.0, 150.0], roll_deg: 2.0, pitch_deg: 2.0, yaw_deg: 5.0}
  sigma_mm: 10.0
  sigma_deg: 0.3
  tau_s: 10.0
water:
  type: clear_oceanic
  turbidity: 1.0
task: hot_stab

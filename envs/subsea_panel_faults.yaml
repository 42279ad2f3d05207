# The reference site with every injected fault on, for testing how a controller notices and
# copes with them. Only the simulator reads `faults:`; a controller must notice each fault from
# what it senses. Each fault has start_s and duration_s (seconds of simulation time): a number,
# or [lo, hi] drawn per episode from its seed; duration_s null (or omitted) lasts to the end.
# At most one fault of each kind. Sweep any field, e.g.
#   ta40 campaign --env subsea_panel_faults --sweep faults.camera_blackout.start_s=5,10,15 ...
# A closed-loop episode lasts about 18 s (hot stab) to 22 s (valve), so every window below
# falls within one; all at once is a stress case. Remove the entries you do not want; see the
# README's table of faults.
base: subsea_panel
id: SubseaPanelFaults-v0
description: As SubseaPanel-v0, with every injected fault (cameras, lamps, gusts, servo, encoder, mount).
faults:
  # Lamp and camera power failure: black frames from the right camera (left | right | both).
  camera_blackout: {start_s: [3.0, 6.0], duration_s: 1.5, cameras: right}
  # The left camera repeats the last frame it sent before the window, while the arm moves.
  frozen_frame: {start_s: [7.0, 9.0], duration_s: 1.5, cameras: left}
  # A silt plume drifts across both views: a soft, brownish-grey, partly opaque blob covering
  # 30 % of the image, crossing from one edge to the opposite one over the window, 0.5 m away.
  occlusion: {start_s: [10.0, 12.0], duration_s: 3.0, cameras: both, coverage: 0.3,
              opacity: 0.85, range_m: 0.5}
  # The port lamps fail (power_factor 0: off): darker images, shadows from starboard only.
  lamp_failure: {start_s: 13.0, duration_s: 4.0, side: port, power_factor: 0.0}
  # Current gusts beyond station keeping: Poisson arrivals at rate_per_min in the window, each a
  # raised-cosine pulse of amplitude_mm over gust_duration_s, with a yaw pulse up to yaw_deg.
  gusts: {start_s: [2.0, 4.0], duration_s: 12.0, rate_per_min: 6.0, amplitude_mm: 40.0,
          gust_duration_s: 4.0, yaw_deg: 0.5}
  # Joint 2's hydraulic gain drops to 20 %: its speed and acceleration limits too, so it lags.
  servo_degradation: {start_s: [5.0, 10.0], duration_s: 4.0, joint: 2, gain_factor: 0.2}
  # Joint 5's encoder jumps by 0.05 rad for 1 s (mode stick: it holds its last reading).
  encoder_glitch: {start_s: [12.0, 15.0], duration_s: 1.0, joint: 5, mode: jump, jump_rad: 0.05}
  # The camera mount is knocked: 3 mm and 0.3 deg in seeded directions, for good (no duration).
  mount_shift: {start_s: [6.0, 10.0], shift_mm: 3.0, rotation_deg: 0.3}

# The reference site in bad weather: current gusts beyond what station keeping holds, six a
# minute on average, each a 60 mm horizontal pulse over 3 s (peak speed about 63 mm/s).
base: subsea_panel
id: SubseaPanelSurge-v0
description: As SubseaPanel-v0, with strong current gusts (6 a minute, 60 mm, 3 s).
drift:
  profile: surge
  gust_rate_per_min: 6.0
  gust_amplitude_mm: 60.0
  gust_duration_s: 3.0

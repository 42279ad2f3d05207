# The shipped hot stab for a site with current gusts beyond station keeping: the same program,
# with more tries. In gusts each engagement succeeds about half the time (the supervisor backs
# off when a surge stops the nose or loads it across); with the 2 retries of hot_stab.yaml, 19 of
# 100 episodes of subsea_panel_surge used them all and aborted (seeds 8300). Each retry costs
# the back-off, a re-localisation at the stand-off and the approach again: about 15 s.
base: hot_stab
name: hot_stab_surge
description: The hot stab of hot_stab.yaml, with 5 retries for gusty sites.
retries: 5

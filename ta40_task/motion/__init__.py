"""Motion: jerk-limited joint moves and straight-line Cartesian segments, within the arm's limits.

Ruckig (0.19, the free version) plans each segment; its intermediate waypoints need a cloud
service and its position limits are ignored, so segments are chained here and every sampled
trajectory is checked against all the limits.
"""

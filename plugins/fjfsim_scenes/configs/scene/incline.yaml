# Verification: a flat three-sphere FJF clump on a tilted steel plate (static friction threshold).
name: incline
incline_deg: 10.0
radius_m: 0.01
duration_s: 1.0
slide_threshold_m: 0.001

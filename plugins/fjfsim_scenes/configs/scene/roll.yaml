# Verification: an FJF sphere rolling on a steel incline against constant rolling friction.
name: roll
incline_deg: 0.0
initial_speed_m_s: 0.5
radius_m: 0.01
duration_s: 3.0

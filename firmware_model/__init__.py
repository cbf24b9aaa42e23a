"""difftrack firmware model: the paper's discrete-time tracking controller,
reference trajectories, odometry, wheel limits, the supervisor and the body
of the fixed-step loop. Pure and deterministic: time arrives as an argument.
"""

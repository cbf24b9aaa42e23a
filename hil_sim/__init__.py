"""difftrack hil_sim: the robot emulator, fault injection, the harness, the CLI, reports and plots."""

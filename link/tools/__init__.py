"""Tools a user runs on a robot's bus (``difftrack drives``): nothing of the bench."""

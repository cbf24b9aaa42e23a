"""difftrack link: CAN (ODrive CANSimple over python-can) and MAVLink (pymavlink)."""

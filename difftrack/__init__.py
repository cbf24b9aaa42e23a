"""difftrack as a library: HIL runs and emulated drives for your own tests.

::

    import difftrack

    result = difftrack.run({"scenario.kind": "circle"}, faults={"drop_rate": 0.05})
    assert result.completed
    assert result.report["tracking"]["rms_cross_track_error_m"] < 0.02
    assert result.trace["wheel_left_cmd_radps"].max() <= 12.0

    with difftrack.EmulatedDrives() as drives:   # two ODrive axes on a bus of their own
        my_code = MyDriveClient(drives.bus)      # your CAN code, on python-can's BusABC
        ...
        drives.advance(0.5)                      # the drives' time, in lockstep with your test

With pytest, the ``hil_run`` and ``emulated_drives`` fixtures
(:mod:`difftrack.pytest_plugin`, registered on install) do the same and
clean up after each test.
"""

from difftrack.api import HilResult, Overrides, configure, run
from difftrack.emulated import EmulatedDrives
from link.runtime.report import RunReport

__all__ = ["EmulatedDrives", "HilResult", "Overrides", "RunReport", "configure", "run"]

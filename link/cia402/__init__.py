"""The CiA 402 drive family: servo drives over CANopen, through the ``canopen`` package.

``[drives] protocol = "cia402"`` selects it; the robot's drive port is then
:class:`link.runtime.cia402_drives.Cia402Drives` (a
:class:`~link.runtime.ports.DriveIO`, as the ODrive family's
:class:`~link.runtime.bus_drives.BusDrives`). docs/deploy.md has the set-up.

Public API (importing this package imports no ``canopen``: the robot's
configuration reads :mod:`~link.cia402.config` whatever the family)
---------------------------------------------------------------------
:class:`Cia402Config`, :class:`Cia402Setup`
    The ``[cia402]`` section, and it with the shared ``[drives]`` keys.
:func:`default_eds`
    The project's own EDS, ``difftrack-drive.eds`` (shipped in this package).

Rooms: :mod:`~link.cia402.profile` (CiA 301/402 words), :mod:`~link.cia402.units`
(the boundary's conversions), :mod:`~link.cia402.config`, :mod:`~link.cia402.pdo`
(the mapping), :mod:`~link.cia402.sdo_channel` and :mod:`~link.cia402.bringup`
(configuration without blocking), :mod:`~link.cia402.feedback` and
:mod:`~link.cia402.axis` (one drive), :mod:`~link.cia402.pair` (both, on
canopen's network), :mod:`~link.cia402.preflight`, :mod:`~link.cia402.tools`
(scan, status, clear-errors), :mod:`~link.cia402.frames` (frames another
master or a second drive would send, for the bench's fault injection).
"""

from link.cia402.config import Cia402Config, Cia402Setup, default_eds

__all__ = ["Cia402Config", "Cia402Setup", "default_eds"]

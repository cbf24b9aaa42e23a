"""GNSS (GPS) positions for the robot, read through gpsd.

- :mod:`~link.gnss.gnss_config`: :class:`GnssConfig`, where gpsd is and the quality table;
- :mod:`~link.gnss.fix`: gpsd's JSON reports parsed, a fix turned into a
  :class:`~firmware_model.fusion.PoseMeasurement` in the local frame (pure);
- :mod:`~link.gnss.gpsd_reader`: :class:`GpsdReader`, the reader thread and the
  per-cycle :meth:`~GpsdReader.drain`.

The integration is one call per control cycle::

    for m in reader.drain(now_s):
        fusion.fuse(m, now_s)

:mod:`link.gnss.gpsd_reader` (and the ``gpsdclient`` library) is imported only
when a reader is made, so a robot without GPS never loads it.
"""

from link.gnss.fix import REASONS, FixConverter, FixCounts, GpsFix, GstErrors, gps_fix_type, parse_report
from link.gnss.gnss_config import GnssConfig

__all__ = ["REASONS", "FixConverter", "FixCounts", "GpsFix", "GnssConfig", "GstErrors", "gps_fix_type",
           "parse_report"]

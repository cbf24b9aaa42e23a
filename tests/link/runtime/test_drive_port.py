"""``[drives] protocol`` picks the robot's drive port, the family's package imported only when it is asked for."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from link.runtime.bus_drives import BusDrives
from link.runtime.cia402_drives import Cia402Drives
from link.runtime.drive_port import open_drive_port
from link.runtime.runtime_config import load_config

ROOT = Path(__file__).resolve().parents[3]


def test_the_protocol_picks_the_port(tmp_path: Path) -> None:
    for protocol, kind in (("odrive", BusDrives), ("cia402", Cia402Drives)):
        port = open_drive_port(load_config(None, [f"drives.protocol={protocol}"]), f"virtual:port-{protocol}",
                               tmp_path / f"{protocol}.log")
        try:
            assert isinstance(port, kind) and port.outputs == ("can.log",)
        finally:
            port.close()


def test_a_family_whose_package_is_missing_is_refused_in_one_line_naming_the_extra(tmp_path: Path) -> None:
    # A robot installed without the cia402 extra: canopen cannot be imported (None in sys.modules).
    code = ("import sys\nsys.modules['canopen'] = None\nfrom link.runtime.main import main\n"
            f"sys.exit(main(['--arm-auto', '--no-progress', '--bus', 'virtual:no-canopen', '--out', "
            f"{str(tmp_path / 'run')!r}, '--set', 'drives.protocol=cia402']))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1] == (
        "difftrack controller: [drives] protocol = 'cia402' needs canopen: pip install 'difftrack[cia402]'")

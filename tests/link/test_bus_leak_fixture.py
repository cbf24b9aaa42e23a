"""tests/conftest.py's ``no_leaks`` fixture fails leaking tests and passes clean ones."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

CONFTEST = Path(__file__).resolve().parents[1] / "conftest.py"

INNER = '''
import subprocess, sys, threading, time, uuid
import can
import pytest

KEEP = []

def test_leaks_a_bus():
    KEEP.append(can.Bus(interface="virtual", channel=uuid.uuid4().hex))

def test_leaks_a_process():
    subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])

def test_leaks_a_thread():
    ev = threading.Event()
    t = threading.Thread(target=ev.wait, args=(30,), daemon=True, name="stuck")
    t.start()

def test_clean_bus_and_process():
    with can.Bus(interface="virtual", channel=uuid.uuid4().hex):
        pass
    subprocess.run([sys.executable, "-c", "pass"], check=True)

@pytest.mark.allow_leaks
def test_marked_may_leak():
    KEEP.append(can.Bus(interface="virtual", channel=uuid.uuid4().hex))

@pytest.fixture
def bus():
    b = can.Bus(interface="virtual", channel=uuid.uuid4().hex)
    yield b
    b.shutdown()

def test_fixture_owned_bus_is_fine(bus):
    assert not bus._is_shutdown
'''


def test_no_leaks_fixture_flags_each_kind_of_leak(pytester: pytest.Pytester):
    pytester.makeconftest(CONFTEST.read_text(encoding="utf-8"))
    pytester.makepyfile(test_inner=INNER)
    result = pytester.runpytest_subprocess("-q", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=6, errors=3)
    out = result.stdout.str()
    assert "open CAN bus VirtualBus" in out
    assert "child process pid" in out
    assert "running thread 'stuck'" in out

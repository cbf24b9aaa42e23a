"""The emulated GNSS receiver: seeded and repeatable, its noise and losses as configured, its reports in process."""

from __future__ import annotations

import math
import statistics

import pytest

from firmware_model.errors import ParameterError
from hil_sim.emulator.gnss import DEFAULT_ORIGIN, GnssReceiver, GnssSensor, GnssStream, nmea_log
from hil_sim.emulator.sensor_config import EmulatorGnssConfig
from link.gnss.fix import FixConverter
from link.gnss.gnss_config import GnssConfig


def GnssReceiverConfig(seed: int = 0, **settings: object) -> tuple[EmulatorGnssConfig, int]:  # noqa: N802
    """The receiver's section and its seed (the run's seed, in a run)."""
    return EmulatorGnssConfig(**settings), seed  # type: ignore[arg-type]


def _receiver(config: tuple[EmulatorGnssConfig, int]) -> GnssReceiver:
    return GnssReceiver(config[0], DEFAULT_ORIGIN, config[1])


def _epochs(config: tuple[EmulatorGnssConfig, int], n: int):  # type: ignore[no-untyped-def]
    rx = _receiver(config)
    out = []
    for _ in range(n):
        t = rx.next_epoch_s
        out.append(rx.measure(0.3 * t, 0.1 * t, 0.0, 0.3))
    return out


def test_the_same_seed_writes_the_same_bytes() -> None:
    cfg = GnssReceiverConfig(seed=7, fix_loss_probability=0.1)
    assert nmea_log(_epochs(cfg, 200)) == nmea_log(_epochs(cfg, 200))
    assert nmea_log(_epochs(cfg, 200)) != nmea_log(_epochs(GnssReceiverConfig(seed=8, fix_loss_probability=0.1),
                                                           200))


def test_a_fix_loss_does_not_shift_the_noise_of_later_epochs() -> None:
    # Every epoch draws its three numbers whatever happens: with an outage the epochs after it are
    # the same as without one.
    plain = _epochs(GnssReceiverConfig(seed=3), 30)
    gap = _epochs(GnssReceiverConfig(seed=3, outages=((1.0, 2.0),)), 30)
    assert [e.measured for e in plain[15:]] == [e.measured for e in gap[15:]]
    assert all(e.measured is None and e.quality is None for e in gap[5:15])


def test_noise_has_the_configured_sigma_and_the_epochs_their_times() -> None:
    epochs = _epochs(GnssReceiverConfig(noise_sigma_m=0.05, rate_hz=10.0, latency_s=0.08, seed=1), 4000)
    dn = [e.measured[0] - e.true[0] for e in epochs if e.measured]
    # The sample std of 4000 normal draws is within 4 % of sigma (its relative std is 1/sqrt(2n) = 1.1 %).
    assert statistics.pstdev(dn) == pytest.approx(0.05, rel=0.04)
    assert abs(statistics.fmean(dn)) < 4 * 0.05 / math.sqrt(4000)
    assert epochs[7].t_s == pytest.approx(0.7) and epochs[7].due_s == pytest.approx(0.78)
    assert epochs[7].utc_s == pytest.approx(EmulatorGnssConfig().utc_at_zero_s + 0.7)


def test_fix_loss_probability_is_about_the_share_of_lost_epochs() -> None:
    epochs = _epochs(GnssReceiverConfig(fix_loss_probability=0.2, seed=2), 5000)
    lost = sum(e.quality is None for e in epochs) / len(epochs)
    assert lost == pytest.approx(0.2, abs=0.02)   # binomial std sqrt(0.16/5000) = 0.0057


def test_sentences_carry_the_quality_and_the_measured_position() -> None:
    epoch = _epochs(GnssReceiverConfig(quality="rtk_float"), 3)[2]
    gga, gst, rmc = epoch.sentences
    assert gga.split(",")[6] == "5" and rmc.split(",")[12].startswith("F")
    assert gst.split(",")[6] == "0.020"
    assert epoch.lat_deg is not None and epoch.measured is not None


def test_in_process_reports_give_the_measured_position_through_the_robots_converter() -> None:
    # The lockstep path: the epoch's reports straight into the converter the robot runs on gpsd's.
    cfg = GnssReceiverConfig(seed=5)
    conv = FixConverter(GnssConfig(clock="synchronised"), DEFAULT_ORIGIN)
    epochs = _epochs(cfg, 20)
    for e in epochs:
        for report in e.reports():
            m = conv.take_report(report, e.due_s, e.utc_s + cfg[0].latency_s, e.due_s)
            if m is not None:
                assert e.measured is not None
                assert (m.x1_m, m.x2_m) == pytest.approx(e.measured, abs=1e-8)
                assert m.t_s == pytest.approx(e.t_s, abs=1e-6)   # synchronised: true at its epoch
                assert m.var_x1_m2 == pytest.approx(0.02 ** 2)
    assert conv.counts.taken == 20


def test_config_names_every_bad_key() -> None:
    with pytest.raises(ParameterError) as info:
        EmulatorGnssConfig(rate_hz=0.0, quality="perfect", talker="gps", outages=((1.0,),))  # type: ignore[arg-type]
    assert {k for k, _ in info.value.violations} == {"rate_hz", "quality", "talker", "outages"}


def _stream_run(seed: int) -> list[tuple[float, float, str]]:
    stream = GnssStream(_receiver(GnssReceiverConfig(rate_hz=5.0, latency_s=0.1, seed=seed)))
    out = []
    for k in range(1, 2001):          # 2 s of 1 ms emulator steps
        t = k * 1e-3
        for e in stream.update(t, 0.3 * t, 0.0):
            out.append((t, e.t_s, e.text()))
    return out


def test_stream_releases_each_epoch_at_its_due_step_and_repeats_bit_for_bit() -> None:
    got = _stream_run(1)
    # Epochs at 0, 0.2, ... 1.8 s, each released at the first step at or after epoch + 0.1 s.
    assert [round(t_epoch, 6) for _, t_epoch, _ in got] == [round(0.2 * k, 6) for k in range(10)]
    assert all(0.0 <= t - (t_epoch + 0.1) < 1e-3 + 1e-9 for t, t_epoch, _ in got)
    assert got == _stream_run(1) and got != _stream_run(2)


def test_the_sensor_on_the_emulators_grid_measures_at_the_epoch_and_delivers_when_due() -> None:
    # Called at 1 ms ticks with a robot at x1 = 0.3 t: epoch k at 0.2 k s measures 0.06 k m (plus the
    # noise, here none) and is delivered at the tick of 0.2 k + 0.1 s.
    delivered: list[tuple[float, float]] = []
    sensor = GnssSensor(_receiver(GnssReceiverConfig(noise_sigma_m=0.0, latency_s=0.1)),
                        lambda e: delivered.append((t_now[0], e.measured[0] if e.measured else math.nan)))
    t_now = [0.0]
    for k in range(0, 1001):
        t = k * 1e-3
        t_now[0] = t
        if sensor.next_time_s() <= t + 1e-9:
            sensor.on_time(t, (0.3 * t, 0.0, 0.0))
    assert [round(t, 6) for t, _ in delivered] == [0.1, 0.3, 0.5, 0.7, 0.9]
    assert [x for _, x in delivered] == pytest.approx([0.0, 0.06, 0.12, 0.18, 0.24], abs=1e-12)

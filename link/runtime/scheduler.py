"""Fixed-rate scheduling of the loop: wall clock with absolute deadlines, or lock-step.

:class:`FixedRateScheduler` runs a cycle on the grid ``start + k * T`` of the
monotonic clock (``time.monotonic_ns``, CLOCK_MONOTONIC, system-wide so an
emulator in another process shares the time base). It sleeps to each absolute
deadline with ``clock_nanosleep(TIMER_ABSTIME)``, never ``sleep(T)``, and
optionally spins the last ``spin_s`` before it. When a cycle ends after the
next deadline, or a wake-up comes a whole period late, the slots already in
the past are skipped: the next cycle runs at the next slot still ahead, is
handed the *measured* time, and no burst of catch-up cycles is ever run.

With ``[loop] sample_sync = "encoder_stream"`` (the default) the grid is
``start + k * T + shift``: a phase lock (:mod:`link.runtime.phase_lock`)
reads, after each cycle, the receive times of the encoder frames the cycle
used and moves ``shift`` (by at most ``sample_slew_fraction * T`` per cycle)
so that cycles start just after the drives' frames arrive. The period stays
T; only the phase moves, and never two cycles in one period.

:class:`LockstepScheduler` is the same interface in simulated time: cycle
``k`` runs at ``start_s + k * T`` at once, without sleeping (plus the
lock's shift when it is given ``[loop]`` options asking for it and the
plant stamps frames with their simulated send times).

Operating-system options (:class:`~link.runtime.loop_config.LoopTimingConfig`)
are applied by :func:`~link.runtime.os_options.apply_loop_options` just before the first cycle and
undone after the last; each one requested is reported, and one that is not
permitted fails soft with its reason. :func:`~link.runtime.os_options.limit_numpy_threads` should be
called before numpy is first imported (first thing in the CLI).

Definitions
-----------
lateness
    wake-up time - the deadline slept for (can exceed T when the wake-up
    itself came a whole period late; the cycle then takes the newest slot
    not after the wake-up).
overrun
    a cycle started after at least one slot was skipped, counted once per
    cycle whatever the number of slots; ``skipped_slots`` counts the slots.
consecutive_overruns
    the slots skipped by the overruns in a row up to and including the
    current cycle (0 when this cycle started on its own slot): a cycle that
    followed one skipped slot adds 1, one that followed a stall of k slots
    adds k, so one stall as long as many overruns counts as many. Read it
    inside the cycle.
"""

from __future__ import annotations

import ctypes
import errno
import time
from collections.abc import Callable
from typing import Protocol

from firmware_model.errors import ParameterError
from link.runtime.loop_config import LoopTimingConfig
from link.runtime.os_options import AppliedOptions, OptionReport, apply_loop_options, libc
from link.runtime.phase_lock import ESTIMATE_SLACK_NS, PhaseLock, make_phase_lock
from link.runtime.timing import TimingLog

Cycle = Callable[[float, int], bool]
"""``cycle(now_s, k) -> keep_going``: ``now_s`` is the measured time, ``k`` the slot index."""

Idle = Callable[[], None]
"""``idle()``: work for the time between two cycles, after a cycle's compute was taken and before the next
starts (simulated time's stand-in for the sleep in which a wall-clock run's writer threads work: the
recorder's writing, :meth:`link.runtime.recording.recorder.Recorder.idle`)."""

Stall = Callable[[float, int], int]
"""``stall(now_s, k) -> slots``: how many slots the cycle of slot ``k`` (run at ``now_s``) over-ran.

Simulated time's stand-in for a cycle that took too long: 0 when it ended
within its period, ``n`` when it ended ``n`` slots late. A lockstep cycle
takes no time, so only a bench that injects overruns hands one in
(:class:`LockstepScheduler`'s ``stall``).
"""

_NS = 1_000_000_000
_TIMER_ABSTIME = 1


class Scheduler(Protocol):
    """What the runner needs from either scheduler (read-only views of their state)."""

    @property
    def period_s(self) -> float:
        """The period T (s)."""
        ...

    @property
    def clock_name(self) -> str:
        """``"wall"`` or ``"sim"``."""
        ...

    @property
    def start_s(self) -> float | None:
        """Time of slot 0 (``None`` before a wall-clock run started)."""
        ...

    @property
    def consecutive_overruns(self) -> int:
        """Slots skipped by the overruns in a row up to and including the current cycle."""
        ...

    @property
    def timing(self) -> TimingLog | None:
        """The current (or last) run's timing log."""
        ...

    @property
    def options_report(self) -> OptionReport:
        """What the operating-system options did."""
        ...

    def now_s(self) -> float: ...

    def run(self, cycle: Cycle, max_cycles: int | None = None, idle: Idle | None = None) -> TimingLog: ...


# -- waiting for a deadline ------------------------------------------------------------


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def absolute_sleeper() -> Callable[[int], None] | None:
    """``sleep_until_ns(deadline)`` on CLOCK_MONOTONIC with TIMER_ABSTIME, or ``None``.

    The deadline is in ``time.monotonic_ns()`` units. A signal (EINTR)
    resumes the same absolute sleep, so it never sleeps past the deadline by
    more than the kernel's wake-up latency.
    """
    lib = libc()
    fn = getattr(lib, "clock_nanosleep", None) if lib is not None else None
    if fn is None:
        return None
    fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.c_void_p]
    fn.restype = ctypes.c_int
    ts = _Timespec()
    ref = ctypes.byref(ts)
    clock_id = time.CLOCK_MONOTONIC

    def sleep_until_ns(deadline_ns: int) -> None:
        ts.tv_sec, ts.tv_nsec = divmod(deadline_ns, _NS)
        while fn(clock_id, _TIMER_ABSTIME, ref, None) == errno.EINTR:
            pass
    return sleep_until_ns


def _relative_sleeper(clock_ns: Callable[[], int]) -> Callable[[int], None]:
    def sleep_until_ns(deadline_ns: int) -> None:
        remaining = deadline_ns - clock_ns()
        if remaining > 0:
            time.sleep(remaining / _NS)
    return sleep_until_ns


# -- the schedulers ---------------------------------------------------------------------


def _check_period(period_s: float, spin_s: float | None) -> None:
    v: list[tuple[str, str]] = []
    ok = isinstance(period_s, (int, float)) and not isinstance(period_s, bool) and 0 < period_s <= 1.0
    if not ok:
        v.append(("period_s", f"must be in (0, 1] s, got {period_s!r}"))
    elif spin_s is not None and spin_s >= period_s:
        v.append(("loop.spin_s", f"must be below the period {period_s} s, got {spin_s}"))
    if v:
        raise ParameterError(v)


class _Overruns:
    """The slots skipped since the last cycle started, and the overruns in a row (module docstring)."""

    __slots__ = ("consecutive", "pending")

    def __init__(self) -> None:
        self.pending = 0
        self.consecutive = 0

    def skip(self, slots: int) -> None:
        """``slots`` slots are skipped before the next cycle."""
        self.pending += slots

    def start_cycle(self, log: TimingLog) -> int:
        """A cycle starts: one overrun logged if slots were skipped; the overruns in a row now."""
        if self.pending:
            log.add_overrun(self.pending)
            self.consecutive += self.pending  # a stall of k slots is k periods without control
            self.pending = 0
        else:
            self.consecutive = 0
        return self.consecutive


def _log_capacity(max_cycles: int | None, configured: int) -> int:
    if max_cycles is not None and (not isinstance(max_cycles, int) or max_cycles < 0):
        raise ValueError(f"max_cycles must be an integer >= 0 or None, got {max_cycles!r}")
    return configured if max_cycles is None else max(1, min(max_cycles, configured))


class FixedRateScheduler:
    """Wall-clock fixed-rate loop on absolute deadlines (see the module docstring).

    Parameters
    ----------
    period_s
        The period T.
    options
        Waiting and operating-system options; defaults when omitted.
    clock_ns
        Monotonic clock in ns (tests inject a fake one).
    sleep_until_ns
        Sleeps until an absolute time of ``clock_ns``. Default: the absolute
        ``clock_nanosleep`` when ``clock_ns`` is ``time.monotonic_ns``, else
        ``time.sleep`` of the remaining time on ``clock_ns`` (right only for
        a clock that runs with CLOCK_MONOTONIC).
    apply_os_options
        Apply the operating-system options in ``run`` (tests with a fake
        clock switch this off; ``spin_s`` applies either way).
    """

    clock_name = "wall"

    def __init__(self, period_s: float, options: LoopTimingConfig | None = None, *,
                 clock_ns: Callable[[], int] = time.monotonic_ns,
                 sleep_until_ns: Callable[[int], None] | None = None,
                 apply_os_options: bool = True) -> None:
        self.options = options if options is not None else LoopTimingConfig()
        _check_period(period_s, self.options.spin_s)
        self.period_s = float(period_s)
        self._period_ns = round(period_s * _NS)
        self._spin_ns = 0 if self.options.spin_s is None else round(self.options.spin_s * _NS)
        self._clock = clock_ns
        if sleep_until_ns is None:
            sleep_until_ns = absolute_sleeper() if clock_ns is time.monotonic_ns else None
        self._sleep_until = sleep_until_ns if sleep_until_ns is not None else _relative_sleeper(clock_ns)
        self._apply_os = apply_os_options
        self.consecutive_overruns = 0
        self.start_s: float | None = None
        self.timing: TimingLog | None = None
        self.options_report: OptionReport = {}

    def now_s(self) -> float:
        """The scheduler's clock now, in s (the time base handed to cycles)."""
        return self._clock() / _NS

    def run(self, cycle: Cycle, max_cycles: int | None = None, idle: Idle | None = None) -> TimingLog:
        """Run ``cycle(now_s, k)`` once per slot until it returns False or ``max_cycles`` ran.

        ``idle()`` runs between each two cycles, after the first's compute was taken, before the wait.

        Returns the run's :class:`~link.runtime.timing.TimingLog` (also kept as
        ``self.timing``); ``self.options_report`` says what was applied.
        Exceptions from ``cycle`` propagate after the options are undone.
        """
        log = TimingLog(_log_capacity(max_cycles, self.options.timing_log_cycles), self.period_s, "wall",
                        late_fraction=self.options.late_fraction)
        self.timing = log
        applied = apply_loop_options(self.options) if self._apply_os else AppliedOptions()
        if not self._apply_os:
            spin = self.options.spin_s
            applied.record("spin_s", spin, spin is not None, "operating-system options not applied")
        self.options_report = applied.report
        try:
            self._loop(cycle, max_cycles, log, idle)
        finally:
            applied.restore()
            sync = log.sample_sync
            if sync is not None:
                applied.record("sample_sync", self.options.sample_sync, sync["applied"], sync["detail"])
        return log

    def _wait(self, deadline: int) -> None:
        clock, sleep_until = self._clock, self._sleep_until
        target = deadline - self._spin_ns
        while clock() < target:
            sleep_until(target)
        while clock() < deadline:
            pass

    def _loop(self, cycle: Cycle, max_cycles: int | None, log: TimingLog, idle: Idle | None) -> None:
        period, clock = self._period_ns, self._clock
        start = clock() + period
        self.start_s = start / _NS
        o = self.options
        lock, unlocked = make_phase_lock(self.period_s, mode=o.sample_sync, stream_period_s=o.sample_stream_period_s,
                                         origin_ns=start, margin_s=o.sample_margin_s,
                                         miss_cost_s=o.sample_miss_cost_s, slew_fraction=o.sample_slew_fraction)
        log.sample_sync = unlocked
        try:
            self._run_grid(cycle, max_cycles, log, start, lock, idle)
        finally:
            if lock is not None:
                log.sample_sync = lock.summary(self.period_s)

    def _run_grid(self, cycle: Cycle, max_cycles: int | None, log: TimingLog, start: int,
                  lock: PhaseLock | None, idle: Idle | None) -> None:
        period, clock = self._period_ns, self._clock
        slot = done = shift = 0
        overruns = _Overruns()
        while max_cycles is None or done < max_cycles:
            deadline = start + slot * period + shift
            self._wait(deadline)
            wake = clock()
            late = wake - deadline
            if late >= period:  # woke a whole period late: take the newest slot not after now
                missed = late // period
                slot += missed
                overruns.skip(missed)
            self.consecutive_overruns = overruns.start_cycle(log)
            log.begin_cycle(slot, wake / _NS, late / _NS)
            keep = cycle(wake / _NS, slot)
            end = clock()
            log.end_cycle((end - wake) / _NS)
            done += 1
            if not keep:
                break
            if idle is not None and done != max_cycles:
                idle()
            if lock is not None:  # the estimate only where it fits, and no deadline moved into the past
                slack = start + (slot + 1) * period + shift - self._spin_ns - clock()
                lock.observe(wake / _NS, log.encoder_arrivals, may_estimate=slack > ESTIMATE_SLACK_NS)
                slack = start + (slot + 1) * period + shift - self._spin_ns - clock()
                shift = lock.step(earlier_max_ns=slack - ESTIMATE_SLACK_NS)
            slot += 1
            over = end - (start + slot * period + shift)
            if over > 0:  # the next slot is already past: skip to the next one ahead
                missed = (over - 1) // period + 1
                slot += missed
                overruns.skip(missed)


class LockstepScheduler:
    """Simulated-time scheduler: cycle ``k`` runs at ``start_s + k * T`` at once, no sleep.

    Parameters
    ----------
    period_s
        The period T.
    start_s
        Time of cycle 0.
    timing_log_cycles
        Capacity of the timing log when ``max_cycles`` is not given.
    measure_compute
        Record each cycle's compute time on ``time.perf_counter_ns``
        (off by default so a simulated run's report is deterministic; the
        compute figures are then ``None``).
    options
        ``[loop]`` options; only ``sample_sync`` (with its stream period and
        slew bound, and no margin: simulated frames arrive when they are
        sent) and ``late_fraction`` apply in simulated time. ``None``: no
        phase lock (the grid is exactly ``start_s + k * T``).
    stall
        Asked after each cycle (when another follows) how many slots it
        over-ran (:data:`Stall`); those slots are skipped as the wall-clock
        scheduler skips them after a real overrun: the next cycle runs at
        the next slot still ahead, counts one overrun, and
        ``consecutive_overruns`` grows by the slots skipped. ``None`` (the
        robot's and the bench's runs): no cycle over-runs.
    """

    clock_name = "sim"

    def __init__(self, period_s: float, *, start_s: float = 0.0, timing_log_cycles: int = 100_000,
                 measure_compute: bool = False, options: LoopTimingConfig | None = None,
                 stall: Stall | None = None) -> None:
        _check_period(period_s, None)
        self.period_s = float(period_s)
        self.start_s = float(start_s)
        self._capacity = timing_log_cycles
        self._measure = measure_compute
        self._options = options
        self._stall = stall
        self._k = 0
        self._shift_ns = 0
        self.consecutive_overruns = 0
        self.timing: TimingLog | None = None
        self.options_report: OptionReport = {}

    def now_s(self) -> float:
        """Simulated time of the cycle in progress (or the next one)."""
        now = self.start_s + self._k * self.period_s
        return now + self._shift_ns / _NS if self._shift_ns else now

    def _phase_lock(self, log: TimingLog) -> PhaseLock | None:
        """The phase lock ``[loop]`` asks for (its state noted in ``log``); ``None`` without options."""
        o = self._options
        if o is None:
            return None
        lock, log.sample_sync = make_phase_lock(
            self.period_s, mode=o.sample_sync, stream_period_s=o.sample_stream_period_s,
            origin_ns=round(self.start_s * _NS), margin_s=0.0, miss_cost_s=o.sample_miss_cost_s,
            slew_fraction=o.sample_slew_fraction)
        return lock

    def run(self, cycle: Cycle, max_cycles: int | None = None, idle: Idle | None = None) -> TimingLog:
        """Run ``cycle(now_s, k)`` for k = 0, 1, ... until it returns False or ``max_cycles`` ran; ``idle()``
        between each two (outside both cycles' compute, as a wall-clock run's sleep)."""
        o = self._options
        log = TimingLog(_log_capacity(max_cycles, self._capacity), self.period_s, "sim",
                        late_fraction=0.1 if o is None else o.late_fraction)
        self.timing = log
        lock = self._phase_lock(log)
        perf = time.perf_counter_ns
        self._k = 0
        self._shift_ns = 0
        done = 0
        overruns = _Overruns()  # as the wall-clock scheduler counts them (only a stall skips slots here)
        while max_cycles is None or done < max_cycles:
            k = self._k
            now = self.now_s()
            self.consecutive_overruns = overruns.start_cycle(log)
            log.begin_cycle(k, now, 0.0)
            t0 = perf() if self._measure else 0
            keep = cycle(now, k)
            log.end_cycle((perf() - t0) / _NS if self._measure else float("nan"))
            if lock is not None:
                lock.observe(now, log.encoder_arrivals)
                self._shift_ns = lock.step()
            self._k = k + 1
            done += 1
            if not keep or done == max_cycles:
                break
            if idle is not None:
                idle()
            if self._stall is not None:
                missed = self._stall(now, k)
                self._k += missed
                overruns.skip(missed)
        if lock is not None:
            log.sample_sync = lock.summary(self.period_s)
        return log

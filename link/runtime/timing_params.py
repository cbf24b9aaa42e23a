"""Configuration of the wall-clock loop's scheduling (TOML ``[loop]``).

The loop period itself is ``controller.period_s``; this section chooses how
the loop waits for each deadline and which operating-system help it asks
for. Options that need privileges are off by default; each one that is
requested fails soft (recorded with its reason) when not permitted. The
figures behind the defaults are in ``shared/reference/timing.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

from firmware_model.config import Violations, check, finite_positive, raise_if


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True, slots=True)
class LoopTimingConfig:
    """How the fixed-rate loop keeps its deadlines.

    Attributes
    ----------
    spin_s
        Sleep until this long before each deadline, then busy-wait on the
        clock (measured: p50 lateness 75-300 us -> about 1 us; CPU cost
        ``spin_s / period``). ``None``: plain absolute sleep. 0.0002-0.0005 s
        is the useful range on a VM. Must be below the period.
    sched_fifo_priority
        SCHED_FIFO priority (1-99) for the loop thread, ``None`` to keep
        SCHED_OTHER. Needs CAP_SYS_NICE or an rtprio limit.
    cpu_affinity
        CPUs the loop thread may run on, ``None`` for no pinning.
    mlockall
        Lock all current and future pages (``mlockall(MCL_CURRENT |
        MCL_FUTURE)``). Needs CAP_IPC_LOCK or a memlock limit.
    timer_slack_ns
        Timer slack of the loop thread (``prctl(PR_SET_TIMERSLACK)``);
        unprivileged and worth about 50 us per wake-up under SCHED_OTHER.
        ``None`` keeps the kernel default (50 us).
    gc_freeze
        ``gc.collect(); gc.freeze(); gc.disable()`` just before the first
        cycle, undone after the last (a full collection costs 7-9 ms with
        python-can, cantools and numpy loaded, more than a 5 ms period).
    numpy_single_thread
        Keep numpy's BLAS from running helper threads (thread-count
        variables before numpy is imported, else a run-time limit).
    cpu_dma_latency_us
        Hold ``/dev/cpu_dma_latency`` at this value for the run (PM QoS, as
        cyclictest does by default with 0). System-wide and needs root;
        belongs in a robot's deployment, not in CI. ``None``: off.
    timing_log_cycles
        Cycles of per-cycle measurements kept (newest kept when a run is
        longer; counts and the maximum cover the whole run).
    """

    spin_s: float | None = None
    sched_fifo_priority: int | None = None
    cpu_affinity: tuple[int, ...] | None = None
    mlockall: bool = False
    timer_slack_ns: int | None = 1
    gc_freeze: bool = True
    numpy_single_thread: bool = True
    cpu_dma_latency_us: int | None = None
    timing_log_cycles: int = 100_000

    def __post_init__(self) -> None:
        v: Violations = []
        check(v, "spin_s", self.spin_s is None or (finite_positive(self.spin_s) and self.spin_s < 1.0),
              f"must be in (0, 1) s or absent (no spin), got {self.spin_s!r}")
        p = self.sched_fifo_priority
        check(v, "sched_fifo_priority", p is None or (_is_int(p) and 1 <= p <= 99),
              f"must be an integer in 1..99 or absent, got {p!r}")
        cpus = self.cpu_affinity
        check(v, "cpu_affinity", cpus is None or (len(cpus) > 0 and all(_is_int(c) and c >= 0 for c in cpus)
                                                  and len(set(cpus)) == len(cpus)),
              f"must be a non-empty list of distinct CPU numbers >= 0 or absent, got {cpus!r}")
        s = self.timer_slack_ns
        check(v, "timer_slack_ns", s is None or (_is_int(s) and s >= 1),
              f"must be an integer >= 1 ns or absent (kernel default), got {s!r}")
        q = self.cpu_dma_latency_us
        check(v, "cpu_dma_latency_us", q is None or (_is_int(q) and q >= 0),
              f"must be an integer >= 0 or absent, got {q!r}")
        n = self.timing_log_cycles
        check(v, "timing_log_cycles", _is_int(n) and n >= 1, f"must be an integer >= 1, got {n!r}")
        for name in ("mlockall", "gc_freeze", "numpy_single_thread"):
            check(v, name, isinstance(getattr(self, name), bool), "must be true or false")
        raise_if(v)

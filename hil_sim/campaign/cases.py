"""The campaign's cases: one fault each, what must happen, and the timeout that bounds it.

Every case is a configuration (``--set``-style overrides) on top of the
shipped defaults: the figure-eight at T = 0.05 s on the realistic plant. A
case's *setup* (keys it needs that are not the fault, e.g. a battery
threshold) also goes into its baseline, so a case is always compared with
the same scenario without the fault. Fault instants are off the 0.1 s
heartbeat grid (``t_f = 8.02 s``) so that detection is not flattered by a
frame that happens to arrive at the fault.

Responses
---------
``tolerate``
    No failsafe may fire; the run completes in a lane of half-width
    :data:`LANE_HALF_WIDTH_M` (cross-track), or identical to the baseline
    where that follows from the fault (frames that change nothing).
``stop``
    The named trigger fires within ``detect`` + 2T of the fault; the
    emulated wheels reach zero; the robot holds until the operator acts,
    then tracking resumes.
``may_stop``
    A fault at a rate: a failsafe is allowed only for a named trigger (the
    data really was stale or wrong). If one fires, ``stop`` applies from
    the failsafe event.
"""

from __future__ import annotations

from dataclasses import dataclass

from hil_sim.run_config import RunConfig

#: |w| below this at both emulated wheels is "zero wheel speed" (2.5 mm/s at the 0.05 m rim).
ZERO_RADPS = 0.05
#: Tolerated faults must keep the robot within this cross-track error (a 1 m lane), chosen, not fitted.
LANE_HALF_WIDTH_M = 0.5
#: A ``smooth`` case's wheel commands after the fault: largest second difference at most this times the
#: baseline's (issue 26's smoothness target, 1.5x, on the largest rather than the 99th percentile).
SMOOTH_FACTOR = 1.5
#: The external pose's cases: the emulated source fused ([localisation] on), its clock offset estimated.
POSE_SETUP = ("localisation.enabled=true", "emulated_pose.enabled=true", "mavlink.pose_delay_s=0.05")


@dataclass(frozen=True, slots=True)
class Case:
    """One row of the campaign.

    Attributes
    ----------
    name, title
        Slug (run directory) and table label.
    fault
        Overrides that inject the fault.
    setup
        Overrides the case needs besides the fault (also in its baseline).
    start_s, duration_s
        Fault window in run time (``None`` start: at a rate, from the start).
    response
        ``tolerate``, ``stop`` or ``may_stop`` (see the module docstring).
    triggers
        Trigger name prefixes expected (``stop``) or allowed (``may_stop``).
    detect
        How the detecting timeout is found (a ``section.key`` of the config,
        or ``overruns``); ``None`` for no detection expected.
    stop_by
        The timeout of the mechanism that actually stops the wheels, when
        not the supervisor's (the drives' watchdog when the controller's
        frames cannot get through).
    identical
        The fault provably changes nothing the controller or the drives act
        on: the trace must equal the baseline's.
    gcs_lost, overruns
        Window of a lost ground-station link / of injected overruns (these
        are not ``[faults]`` keys: see :mod:`hil_sim.campaign.hooks`).
    process
        Runs in wall time with processes (see :mod:`hil_sim.campaign.process_run`).
    transport_delay_s
        The frames that carry the stop may themselves be held back this long
        (the delay case): added to the physical stop bound.
    counted
        The report must count the injected fault: ``(counter, minimum)``,
        a ``[faults]`` bus counter summed over both directions (``dropped``,
        ``garbage``...), an emulator ``faults_injected`` counter,
        ``gcs_suppressed`` / ``injected_overruns``, ``write_errors`` (the
        fewer of the trace's and ``can.log``'s) or ``commands_not_in_control``.
    full_disk
        Files of the run directory put on a full disk before the run
        (symlinks to ``/dev/full``: every write fails with ENOSPC).
    second_gcs
        Window in which a second, unsigned ground station (another system
        id) tries to take the robot over; the first station arms it and
        selects AUTO (no campaign operator).
    expect
        The expectation in words, where the case states its own (a process case).
    note
        What the row shows, in a sentence (for the Markdown table).
    warns
        Triggers that must be announced as warnings (``[failsafe] pose_action
        = "continue"``: an event naming them, no failsafe).
    smooth
        The wheel commands after the fault must be as smooth as the
        baseline's (their largest second difference at most
        :data:`SMOOTH_FACTOR` times the baseline's over the same time).
    alone
        A process case judged on its timing at a short period (T = 10 ms):
        run by itself, not beside another process case, as a robot's
        controller has its computer (beside another on two cores the
        PARAM_SET flood's loop overran 365 times; alone, once).
    """

    name: str
    title: str
    fault: tuple[str, ...] = ()
    setup: tuple[str, ...] = ()
    start_s: float | None = None
    duration_s: float | None = None
    response: str = "tolerate"
    triggers: tuple[str, ...] = ()
    detect: str | None = None
    stop_by: str | None = None
    identical: bool = False
    gcs_lost: tuple[float, float] | None = None
    overruns: tuple[float, float, int] | None = None
    process: bool = False
    transport_delay_s: float = 0.0
    counted: tuple[str, int] | None = None
    full_disk: tuple[str, ...] = ()
    second_gcs: tuple[float, float] | None = None
    expect: str = ""
    note: str = ""
    alone: bool = False
    warns: tuple[str, ...] = ()
    smooth: bool = False

    @property
    def gcs(self) -> bool:
        """The case runs with a (simulated) ground station."""
        return (self.gcs_lost is not None or self.second_gcs is not None
                or "failsafe.gcs_required=true" in self.setup)

    @property
    def fault_end_s(self) -> float | None:
        """End of the fault window (``None``: at a rate, or until the end)."""
        if self.start_s is None or self.duration_s is None:
            return None
        return self.start_s + self.duration_s

    def expectation(self) -> str:
        """The row's expectation in words."""
        if self.expect:
            return self.expect
        trig = " or ".join(f"`{t}*`" for t in self.triggers)
        if self.full_disk:
            files = " and ".join(f"`{f}`" for f in self.full_disk)
            return (f"{files} on a full disk: no failsafe; completes; wheels as in the baseline; "
                    "every write error counted")
        if self.second_gcs is not None:
            return ("the second station's disarm, mode changes and `RBT_SPD_MAX=0` refused (counted); the "
                    "first keeps control; wheel limit holds; trace identical to the baseline")
        if self.response == "tolerate":
            if self.identical:
                return "no failsafe; trace identical to the baseline"
            extra = "".join((f"; warns {' and '.join(f'`{w}`' for w in self.warns)}" if self.warns else "",
                             f"; wheel commands as smooth as the baseline's (x{SMOOTH_FACTOR:g})" if self.smooth
                             else ""))
            return f"no failsafe; completes within the {LANE_HALF_WIDTH_M:g} m lane" + extra
        if self.response == "may_stop":
            return (f"no failsafe, or only {trig} (data really stale/wrong), then a stop within bound "
                    "and resume on command")
        by = f", wheels stopped by `{self.stop_by}`" if self.stop_by else ""
        return (f"{trig} within `{self.detect}` + 2T{by}; zero wheel speed within bound; holds until "
                "commanded; resumes")


def resolve_timeout(spec: str | None, config: RunConfig, case: Case) -> float | None:
    """The timeout named by ``spec`` in ``config``, in seconds.

    ``overruns``: the supervisor trips after ``max_consecutive_overruns + 1``
    overrun cycles in a row, each lasting ``1 + skip`` periods.
    """
    if spec is None:
        return None
    if spec == "overruns":
        assert case.overruns is not None
        limit = config.failsafe.max_consecutive_overruns
        assert limit is not None
        return (limit + 1) * (1 + case.overruns[2]) * config.controller.period_s
    section, key = spec.split(".", 1)
    value = getattr(getattr(config, section), key)
    return None if value is None else float(value)


def sim_cases(*, quick: bool = False) -> list[Case]:
    """The simulated-time cases (``quick``: a few of them on a shorter path, for the test suite)."""
    tf = 3.02 if quick else 8.02
    period = 0.05
    garbage_rate = 10_000 / (2 * 21.0)  # both directions, ~21 s of run: >= 1e4 frames in all
    cases = [
        Case("loss_1pct", "frame loss 1 %", ("faults.drop_rate=0.01",), counted=("dropped", 1),
             note="every frame, both directions, lost with p = 0.01"),
        Case("loss_5pct", "frame loss 5 %", ("faults.drop_rate=0.05",), counted=("dropped", 1)),
        Case("loss_20pct", "frame loss 20 %", ("faults.drop_rate=0.2",), response="may_stop", counted=("dropped", 1),
             triggers=("heartbeat_lost_", "encoder_stale_", "drive_error_", "drive_not_closed_loop_"),
             note="4 heartbeats in a row lost (p = 0.2^4 per heartbeat) is a real heartbeat loss"),
        Case("burst_0.5s", "burst loss 0.5 s",
             (f"faults.drop_window_start_s={tf:g}", "faults.drop_window_duration_s=0.5"),
             start_s=tf, duration_s=0.5, response="stop", triggers=("encoder_stale_",),
             detect="failsafe.encoder_timeout_s", stop_by="emulator.watchdog_timeout_s",
             counted=("dropped_window", 1),
             note="the stop ramp cannot reach the drives: their watchdog stops the wheels"),
        Case("delay_2T", "delays up to 2T", ("faults.delay_rate=1.0", f"faults.delay_max_s={2 * period}"),
             response="may_stop", triggers=("encoder_stale_",), counted=("delayed", 1), transport_delay_s=2 * period,
             note="every frame held back U(0, 2T]: an encoder gap of a whole period can occur"),
        Case("duplicate_10pct", "duplicated frames 10 %", ("faults.duplicate_rate=0.1",), identical=True,
             counted=("duplicated", 1),
             note="a duplicate carries the same value at the same instant"),
        Case("reorder_10pct", "reordered frames 10 %", ("faults.reorder_rate=0.1",), counted=("reordered", 1)),
        Case("corrupt_1pct", "corrupted payloads 1 %", ("faults.corrupt_rate=0.01",), response="may_stop",
             counted=("corrupted", 1),
             triggers=("drive_not_closed_loop_", "drive_error_", "encoder_", "heartbeat_lost_"),
             note="one flipped bit; a heartbeat whose state byte still decodes trips the drive checks"),
        Case("garbage_1e4", "10^4 random garbage frames",
             # 63: the broadcast id 0x3F, which every 0.6 drive takes frames on as its own
             (f"faults.garbage_frames_per_s={garbage_rate:.1f}", "faults.garbage_exclude_nodes=[0, 1, 63]"),
             identical=True, counted=("garbage", 10_000),
             note="random ids, lengths, payloads; not on the drives' node ids (nor the 0.6 broadcast id)"),
        Case("bus_off_1s", "bus-off 1 s", (f"faults.bus_off_start_s={tf:g}", "faults.bus_off_duration_s=1.0"),
             start_s=tf, duration_s=1.0, response="stop", triggers=("encoder_stale_",),
             detect="failsafe.encoder_timeout_s", stop_by="emulator.watchdog_timeout_s",
             counted=("bus_off_refused", 1),
             note="sends refused, nothing received; the drives' watchdog stops the wheels"),
        Case("frozen_encoder_1s", "frozen encoder estimates 1 s (left)",
             (f"faults.frozen_encoder_start_s={tf:g}", "faults.frozen_encoder_duration_s=1.0"),
             start_s=tf, duration_s=1.0, response="stop", triggers=("encoder_frozen_left",),
             detect="failsafe.encoder_frozen_timeout_s", counted=("frozen_encoder_frames", 1),
             note="fresh frames with a stale value: the angle stands still under a command"),
        Case("heartbeat_stop_1s", "left heartbeat stops 1 s",
             (f"faults.heartbeat_stop_start_s={tf:g}", "faults.heartbeat_stop_duration_s=1.0"),
             start_s=tf, duration_s=1.0, response="stop", triggers=("heartbeat_lost_left",),
             detect="failsafe.heartbeat_timeout_s", counted=("heartbeats_suppressed", 1)),
        Case("error_raise", "drive error raised (left)",
             (f"faults.error_raise_start_s={tf:g}", "faults.error_raise_duration_s=0.5"),
             start_s=tf, duration_s=0.5, response="stop", triggers=("drive_error_left",),
             detect="emulator.heartbeat_period_s", counted=("errors_raised", 1),
             note="the drive disarms itself; the error shows in its next heartbeat"),
        Case("silent_idle", "drive silently IDLE, error 0 (left)", (f"faults.silent_idle_at_s={tf:g}",),
             start_s=tf, response="stop", triggers=("drive_not_closed_loop_left",),
             detect="emulator.heartbeat_period_s", counted=("silent_idles", 1), note="ODrive #700"),
        Case("voltage_sag", "bus voltage sag below battery_low_v",
             (f"faults.voltage_sag_start_s={tf:g}", "faults.voltage_sag_duration_s=1.0", "faults.voltage_sag_v=6.0"),
             setup=("failsafe.battery_low_v=20.0", "emulator.bus_voltage_period_s=0.1"),
             start_s=tf, duration_s=1.0, response="stop", triggers=("battery_low",),
             detect="emulator.bus_voltage_period_s", counted=("voltage_sag_frames", 1),
             note="24 V - 6 V = 18 V < 20 V"),
        Case("gcs_lost", "ground-station heartbeat lost (required)", setup=("failsafe.gcs_required=true",),
             start_s=tf, duration_s=4.0, response="stop", triggers=("gcs_lost",), detect="failsafe.gcs_timeout_s",
             gcs_lost=(tf, 4.0), counted=("gcs_suppressed", 1),
             note="real MAVLink endpoint, simulated GCS over an in-memory transport"),
        Case("overruns", "stream of loop overruns (injected)", start_s=tf, duration_s=0.5, response="stop",
             triggers=("overruns",), detect="overruns", overruns=(tf, 0.5, 1), counted=("injected_overruns", 4),
             note="injected: one slot skipped after every cycle for 0.5 s (see hooks.InjectedOverruns)"),
        Case("error_frames_1000", "error-frame flood 1000/s", ("faults.error_frames_per_s=1000.0",),
             identical=True, counted=("error_frames", 5_000),
             note="each error frame makes recv raise, as python-can's udp_multicast does; skipped, counted"),
        Case("second_master", "second master streams setpoints 1 s",
             (f"faults.foreign_setpoints_start_s={tf:g}", "faults.foreign_setpoints_duration_s=1.0"),
             start_s=tf, duration_s=1.0, response="stop", triggers=("second_master_",),
             detect="controller.period_s", counted=("foreign_setpoints", 1),
             note="another host's Set_Input_Vel (0 turns/s, 20/s) to both drives; FAILSAFE holds the robot"),
        Case("duplicate_node", "second drive on the same node ids 1.5 s",
             (f"faults.ghost_drive_start_s={tf:g}", "faults.ghost_drive_duration_s=1.5"),
             start_s=tf, duration_s=1.5, response="stop", triggers=("duplicate_node_",),
             detect="failsafe.duplicate_node_window_s", counted=("ghost_frames", 1),
             note="each heartbeat and encoder frame also arrives 37 ms later, as from a second drive"),
        Case("disk_full", "disk full under trace.csv and can.log", full_disk=("trace.csv", "can.log"),
             counted=("write_errors", 1),
             note="both symlinked to /dev/full before the run: every write fails with ENOSPC"),
        Case("second_gcs", "second unsigned ground station tries to take over 2 s",
             setup=("failsafe.gcs_required=true",), start_s=tf, duration_s=2.0, second_gcs=(tf, 2.0),
             counted=("commands_not_in_control", 10), identical=True,
             note="system 254 sends disarm, HOLD, GUIDED and RBT_SPD_MAX=0 at 5 Hz while 255 (which armed) "
                  "commands"),
    ]
    cases += pose_cases(tf)
    if quick:
        keep = {"loss_5pct", "burst_0.5s", "duplicate_10pct", "heartbeat_stop_1s", "silent_idle", "gcs_lost",
                "overruns", "error_frames_1000", "second_master", "duplicate_node", "disk_full",
                "second_gcs", "pose_lost", "pose_reset"}
        cases = [c for c in cases if c.name in keep]
    return cases


def pose_cases(tf: float) -> list[Case]:
    """The external pose's cases (issue 26): the emulated source lost, frozen, jumping, reset, delayed."""
    return [
        # pose_action "hold" is part of the fault: before it, nothing triggers, so the baseline is the others'.
        Case("pose_lost", "external pose lost 2 s (pose_action hold)",
             (f"emulated_pose.lost_start_s={tf:g}", "emulated_pose.lost_duration_s=2.0",
              "failsafe.pose_action=hold"), setup=POSE_SETUP,
             start_s=tf, duration_s=2.0, response="stop", triggers=("pose_source_stale",),
             detect="failsafe.pose_timeout_s", counted=("pose_lost", 1),
             note="the companion computer stops sending; the robot holds, and resumes once poses come again"),
        Case("pose_frozen", "external pose frozen 4 s",
             (f"emulated_pose.frozen_start_s={tf:g}", "emulated_pose.frozen_duration_s=4.0"), setup=POSE_SETUP,
             start_s=tf, duration_s=4.0, warns=("pose_rejected",), counted=("pose_frozen", 1),
             note="fresh stamps, the pose of the freeze: refused by the gate once the robot has moved on; it goes "
                  "on on its wheels, warned"),
        Case("pose_jump_1m", "external pose jumps 1 m (no reset)", (f"emulated_pose.jump_at_s={tf:g}",),
             setup=POSE_SETUP, start_s=tf, warns=("pose_rejected",), counted=("pose_jumped", 1),
             note="every pose from then on 1 m off along x1: refused, never fused; the wheels and the learnt "
                  "geometry to the end"),
        Case("pose_reset", "external pose reset (new frame 0.8 m, 29 deg away)",
             (f"emulated_pose.reset_at_s={tf:g}", "localisation.gate_chi2=none"), setup=POSE_SETUP, start_s=tf,
             smooth=True, counted=("pose_resets", 1),
             note="reset_counter + 1 and a new frame: re-aligned on its first poses, nothing jumps (the gate off: "
                  "the re-alignment alone keeps the new frame from the wheels)"),
        Case("pose_delay_0.5s", "external pose 0.5 s late for 0.5 s",
             (f"emulated_pose.delay_burst_start_s={tf:g}", "emulated_pose.delay_burst_duration_s=0.5",
              "emulated_pose.delay_burst_s=0.5"), setup=POSE_SETUP, start_s=tf, duration_s=0.5,
             counted=("pose_delayed", 1),
             note="arrivals 0.55 s after the pose was true: older than the fusion's 0.5 s horizon, dropped "
                  "(too old); the wheels bridge the gap"),
    ]


def process_cases(*, quick: bool = False) -> list[Case]:
    """The wall-time cases: processes killed and restarted, and the deployed controller with a ground station."""
    return [
        Case("emulator_restart", "emulator process killed and restarted", response="stop",
             triggers=("encoder_stale_", "heartbeat_lost_"), detect="failsafe.encoder_timeout_s", process=True,
             note="SIGKILL mid-path, a new emulator 1 s later on the same bus"),
        Case("controller_restart", "controller process killed and restarted mid-path", response="stop",
             triggers=(), detect=None, stop_by="emulator.watchdog_timeout_s", process=True,
             note="SIGKILL mid-path; the drives' watchdog stops the wheels; a new controller 1.5 s later"),
        Case("mission_auto", "40-waypoint mission uploaded in AUTO (ground station)", process=True,
             expect="no failsafe (overruns or other), no drive watchdog trip; lateness p99 < 2T, max < the "
                    "watchdog timeout, skipped slots <= 5 %; the mission accepted, flown (within 0.15 m of "
                    "items 2, 3, 39, 40), item 40 reached at the path's end",
             note="`difftrack controller --mavlink`; the campaign is the ground station (pymavlink, UDP)"),
        Case("fragment_flood", "MAVLink fragment flood 20000/s for 3 s", process=True,
             expect="no failsafe, no drive watchdog trip; lateness p99 < 2T, max < the watchdog timeout, skipped "
                    "slots <= 5 %; the endpoint's budget binds (rx_deferred); the path completes",
             note="10-byte HEARTBEAT prefixes from a second socket while the robot follows the figure-eight"),
        Case("run_killed", "`difftrack run --bus udp` killed (SIGKILL) mid-run", process=True,
             expect="trace.csv keeps every row up to the kill, well formed; the emulator child ends by itself",
             note="the bench's run with its emulator child; SIGKILL by pid once 50 rows are in the trace"),
        Case("run_two_sigterms", "two SIGTERMs 10 ms apart to a long `difftrack run`", process=True,
             expect="a whole report.json (outcome operator, stopped by SIGTERM, rows counted), no temporary "
                    "file; exit 4 (or the second SIGTERM's once the report was out)",
             note="lockstep, 600 s at T = 0.01 s; the second signal lands while the run winds down"),
        Case("param_flood", "PARAM_SET flood 500/s for 10 s in AUTO at T = 10 ms (ground station)", process=True,
             alone=True,
             expect="no failsafe (GCS lost, overruns or other), no drive watchdog trip; lateness p99 < 2T, max < "
                    "the watchdog timeout, skipped slots <= 5 %; every set answered or counted dropped; the path "
                    "completes",
             note="`difftrack controller --mavlink`; a gain 1 % off and back, each set a new controller"),
        Case("survey_auto", "8-waypoint survey (600 m legs) uploaded in AUTO (ground station)", process=True,
             expect="no failsafe, no drive watchdog trip; lateness p99 < 2T, max < the watchdog timeout, skipped "
                    "slots <= 5 %; the survey accepted, installed (over 100,000 steps) and tracked (progress > 0); "
                    "the run ends at its --duration",
             note="`difftrack controller --mavlink`, T = 50 ms; about 165,000 steps planned and prepared off the "
                  "cycle"),
        Case("param_file_mavproxy", "MAVProxy `param load` of the gains, 1 % off and back, once a second in AUTO at "
             "T = 10 ms", process=True, alone=True,
             expect="no failsafe, no drive watchdog trip; lateness p99 < 2T, max < the watchdog timeout, skipped "
                    "slots <= 5 %; 8 loads, each changing all 9 gains, every set accepted; the path completes",
             note="`difftrack controller --mavlink`; the ground station is MAVProxy, driven on its console"),
    ]


def quick_setup(quick: bool) -> tuple[str, ...]:
    """A shorter path for the quick campaign (8 s instead of 20 s)."""
    return ("scenario.duration_s=8.0",) if quick else ()

"""LoopTimingConfig: defaults, validation naming the key, TOML [loop] loading."""

from __future__ import annotations

import tomllib

import pytest

from firmware_model.config import section_from_mapping
from firmware_model.errors import ParameterError
from link.runtime.timing_params import LoopTimingConfig


def test_loop_defaults_need_no_privilege():
    c = LoopTimingConfig()
    assert (c.sched_fifo_priority, c.cpu_affinity, c.mlockall, c.cpu_dma_latency_us) == (None, None, False, None)
    assert (c.spin_s, c.timer_slack_ns, c.gc_freeze, c.numpy_single_thread) == (None, 1, True, True)


@pytest.mark.parametrize(("key", "value"), [
    ("spin_s", 0.0),
    ("spin_s", 1.0),
    ("sched_fifo_priority", 0),
    ("sched_fifo_priority", 100),
    ("cpu_affinity", ()),
    ("cpu_affinity", (0, 0)),
    ("cpu_affinity", (-1,)),
    ("timer_slack_ns", 0),
    ("cpu_dma_latency_us", -1),
    ("timing_log_cycles", 0),
    ("mlockall", 1),
])
def test_loop_bad_value_raises_parameter_error_naming_key(key, value):
    with pytest.raises(ParameterError) as info:
        LoopTimingConfig(**{key: value})
    assert [k for k, _ in info.value.violations] == [key]


def test_loop_from_toml_table():
    table = tomllib.loads("""
        [loop]
        spin_s = 0.0003
        sched_fifo_priority = 80
        cpu_affinity = [1]
        mlockall = true
        cpu_dma_latency_us = 0
    """)["loop"]
    c = section_from_mapping(LoopTimingConfig, table, "loop")
    assert (c.spin_s, c.sched_fifo_priority, c.cpu_affinity, c.mlockall, c.cpu_dma_latency_us) == (
        0.0003, 80, (1,), True, 0)


def test_loop_toml_unknown_key_named_with_section():
    with pytest.raises(ParameterError) as info:
        section_from_mapping(LoopTimingConfig, {"fifo": 80}, "loop")
    assert info.value.violations[0][0] == "loop.fifo"

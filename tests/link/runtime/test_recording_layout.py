"""The Foxglove layout shipped in docs/ and the channel table in docs/foxglove.md are the code's."""

from __future__ import annotations

import json
from pathlib import Path

from link.runtime.recording.channels import BY_TOPIC, CHANNELS
from link.runtime.recording.layout import LOG_TOPIC, SCENE_TOPICS, layout, layout_json, message_paths
from link.runtime.recording.schemas import SCHEMAS

ROOT = Path(__file__).resolve().parents[3]


def test_the_shipped_layout_is_the_one_the_module_writes() -> None:
    # Regenerate with: python -m link.runtime.recording.layout > docs/foxglove-layout.json
    assert (ROOT / "docs" / "foxglove-layout.json").read_text(encoding="utf-8") == layout_json()


def test_every_message_path_of_the_layout_names_a_field_of_its_channels_schema() -> None:
    paths = message_paths()
    assert paths
    for path in paths:
        topic, _, field = path.partition(".")
        assert field in SCHEMAS[BY_TOPIC[topic].schema]["properties"], path


def test_the_layouts_panels_show_channels_that_exist_and_are_all_arranged() -> None:
    assert set(SCENE_TOPICS) | {LOG_TOPIC} <= set(BY_TOPIC)
    doc = layout()

    def leaves(node: object) -> list[str]:
        if isinstance(node, str):
            return [node]
        assert isinstance(node, dict)
        return leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(doc["layout"])) == sorted(doc["configById"])
    json.dumps(doc, allow_nan=False)  # plain JSON


def test_the_docs_list_every_channel_with_its_schema() -> None:
    text = (ROOT / "docs" / "foxglove.md").read_text(encoding="utf-8")
    for channel in CHANNELS:
        assert f"| `{channel.topic}` | `{channel.schema}` |" in text, channel.topic


def test_every_panel_setting_is_named_as_the_foxglove_sdk_describes_the_panel() -> None:
    import foxglove.layouts as fl

    def keys(model: object) -> set[str]:
        return set(model._to_dict())  # type: ignore[attr-defined]

    title = {"foxglovePanelTitle"}  # an exported layout's panel title, kept in the panel's settings
    config = layout()["configById"]
    three_d = config["3D!map"]
    assert set(three_d) - title <= keys(fl.ThreeDeeConfig())
    assert set(three_d["cameraState"]) <= keys(fl.ThreeDeeCameraState())
    assert set(three_d["layers"]["grid"]) <= keys(fl.BaseRendererGridLayerSettings())
    for topic, settings in three_d["topics"].items():
        model = fl.BaseRendererPoseTopicSettings() if topic.startswith("/pose/") else \
            fl.BaseRendererSceneUpdateTopicSettings()
        assert set(settings) <= keys(model), topic
    for panel in ("Plot!errors", "Plot!wheels"):
        assert set(config[panel]) - title <= keys(fl.PlotConfig())
        assert all(set(series) <= keys(fl.PlotSeries(value="")) for series in config[panel]["paths"])
    states = config["StateTransitions!state"]
    assert set(states) - title <= keys(fl.StateTransitionsConfig())
    assert all(set(series) <= keys(fl.StateTransitionsSeries(value="")) for series in states["paths"])
    assert set(config["RosOut!supervisor"]) - title <= keys(fl.LogConfig())

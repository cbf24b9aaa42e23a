"""``load_json``: the one reader of a run's JSON outputs, shared by the campaign and the process cases."""

from __future__ import annotations

from pathlib import Path

from hil_sim.campaign.jsonfile import load_json


def test_load_json_reads_an_object_and_says_none_for_missing_or_half_written_files(tmp_path: Path) -> None:
    (tmp_path / "report.json").write_text('{"completed": true, "events": []}\n', encoding="utf-8")
    (tmp_path / "killed.json").write_text('{"completed": tr', encoding="utf-8")  # a writer killed mid-file
    assert load_json(tmp_path / "report.json") == {"completed": True, "events": []}
    assert load_json(tmp_path / "killed.json") is None
    assert load_json(tmp_path / "missing.json") is None

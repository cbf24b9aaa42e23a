"""difftrack compare: runs side by side in a Markdown table and a figure; and the CLI's basics."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from PIL import Image

from hil_sim.cli import main
from hil_sim.compare import labels_for

# The module fixture runs once per worker process: every test here on one worker (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("test_compare")


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The exact plant in lockstep with the default poles, and with faster heading poles."""
    base = tmp_path_factory.mktemp("runs")
    a, b = base / "default", base / "fast"
    assert main(["run", "--plant", "ideal", "--clock", "sim", "--out", str(a), "--no-progress", "--no-plot"]) == 0
    assert main(["run", "--plant", "ideal", "--clock", "sim", "--out", str(b), "--no-progress", "--no-plot",
                 "--set", "controller.poles_full_1=[0.3,0.4]"]) == 0
    return a, b


def test_compare_tables_each_runs_own_figures_side_by_side(two_runs: tuple[Path, Path], tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    a, b = two_runs
    assert main(["compare", str(a), str(b), "--out", str(tmp_path)]) == 0
    md = (tmp_path / "compare.md").read_text()
    assert capsys.readouterr().out.startswith(md)
    header = next(line for line in md.splitlines() if line.startswith("| |"))
    assert header == "| | **default** | **fast** |"
    row = next(line for line in md.splitlines() if line.startswith("| position error rms / max / final"))
    for run_dir, cell in zip((a, b), row.split("|")[2:4], strict=True):
        tr = json.loads((run_dir / "report.json").read_text())["tracking"]
        want = " / ".join(f"{tr[k]:.4g}" for k in ("rms_position_error_m", "max_position_error_m",
                                                    "final_position_error_m"))
        assert cell.strip() == want
    with Image.open(tmp_path / "compare.png") as img:
        assert img.size[0] >= 1200


def test_compare_takes_a_replay_beside_a_run_and_refuses_what_is_neither(two_runs: tuple[Path, Path],
                                                                         tmp_path: Path) -> None:
    a, _ = two_runs
    fake = tmp_path / "replay"
    fake.mkdir()
    (fake / "trace.csv").write_bytes((a / "trace.csv").read_bytes())
    (fake / "replay.json").write_text(json.dumps({"peak_wheel_command_radps": 3.5, "max_wheel_speed_radps": 12.0}))
    assert main(["compare", str(a), str(fake), "--out", str(tmp_path / "c"), "--no-plot"]) == 0
    md = (tmp_path / "c" / "compare.md").read_text()
    assert "| outcome | completed (exit 0) | replay of a CAN log |" in md
    assert "| peak wheel command [rad/s] |" in md and "| 3.5 |" in md
    assert main(["compare", str(tmp_path / "nothing-here"), "--out", str(tmp_path / "d")]) == 2
    assert main(["compare", str(a), str(fake), "--labels", "one", "--out", str(tmp_path / "e")]) == 2


def test_labels_are_the_directory_names_made_unique_by_their_parents() -> None:
    assert labels_for([Path("/x/a/run"), Path("/x/b/run")]) == ["a/run", "b/run"]
    assert labels_for([Path("/x/a"), Path("/x/b")]) == ["a", "b"]


def test_bare_difftrack_prints_help_and_runs_nothing(capsys: pytest.CaptureFixture[str], tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: difftrack") and "compare" in out and "replay" in out
    assert not (tmp_path / "runs").exists()  # it once started a 20 s run here


def test_version_is_the_installed_distributions(capsys: pytest.CaptureFixture[str]) -> None:
    from importlib.metadata import version

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"difftrack {version('difftrack')}"


def test_readme_first_command_runs_difftrack_run_explicitly() -> None:
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    first_block = readme.split("```sh", 1)[1].split("```", 1)[0]
    assert "difftrack run" in first_block.splitlines()[1]

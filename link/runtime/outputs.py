"""The run directory: never a stale output beside new ones, and a failed run marked as such.

:func:`prepare_run_dir` is called before anything of a run is written: it
creates the directory or, when it is reused, removes the outputs an earlier
run left there (so a complete-looking ``report.json`` never sits beside a
new, partial trace). :func:`mark_failed` is called when a run could not
start or ended in an error: an empty directory this run created is removed,
otherwise ``incomplete.json`` says what happened and which files were
written.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

#: Every file a run may write into its directory (the runner's, the plants', the bench's).
RUN_OUTPUTS = ("report.json", "run-config.toml", "trace.csv", "timing.csv", "can.log", "plot.png",
               "telemetry.tlog", "emulator.log", "truth.csv", "emulator.json", "emulator.stderr",
               "emulator.ready", "incomplete.json", "campaign.json", "run.mcap")


class RunDirError(OSError):
    """The run directory cannot be used (a file, not writable, ...)."""


def prepare_run_dir(out_dir: Path) -> bool:
    """Make ``out_dir`` ready for a run; True when this call created it.

    Raises
    ------
    RunDirError
        ``out_dir`` is a file, lies under a file, or cannot be created or
        written.
    """
    out_dir = Path(out_dir)
    created = not out_dir.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as exc:
        raise RunDirError(f"run directory {str(out_dir)!r}: a file is in the way ({exc.strerror})") from exc
    except OSError as exc:
        raise RunDirError(f"run directory {str(out_dir)!r} cannot be created: {exc.strerror or exc}") from exc
    if not out_dir.is_dir():
        raise RunDirError(f"run directory {str(out_dir)!r} is not a directory")
    if not os.access(out_dir, os.W_OK | os.X_OK):
        raise RunDirError(f"run directory {str(out_dir)!r} is not writable")
    for name in RUN_OUTPUTS:
        try:
            (out_dir / name).unlink(missing_ok=True)
        except IsADirectoryError:
            raise RunDirError(f"run directory {str(out_dir)!r}: {name} is a directory") from None
        except OSError as exc:
            raise RunDirError(f"run directory {str(out_dir)!r}: cannot remove the old {name} "
                              f"({exc.strerror or exc})") from exc
    return created


def mark_failed(out_dir: Path, error: str, *, created: bool) -> Path | None:
    """After a failed run: remove ``out_dir`` if this run created it and left it empty, else mark it.

    Returns the ``incomplete.json`` written, or ``None`` (nothing to mark,
    or the directory could not be written).
    """
    out_dir = Path(out_dir)
    if not out_dir.is_dir():
        return None
    files = sorted(p.name for p in out_dir.iterdir() if p.name != "incomplete.json")
    if not files and created:
        try:
            out_dir.rmdir()
        except OSError:
            pass
        return None
    path = out_dir / "incomplete.json"
    try:
        path.write_text(json.dumps({"status": "failed", "error": error, "files": files}, indent=2) + "\n",
                        encoding="utf-8")
    except OSError:
        return None
    return path

"""Output faults of every command that writes results (issue 12): a file or /dev/null as
``-o``, a full disk, a read-only file system. Each is one line on stderr and exit 2, and
never leaves a half-written run folder (nor a staging folder) behind."""

from __future__ import annotations

import errno
import os
from pathlib import Path
from typing import Any

import pytest

import gnss_ins.io.output
from gnss_ins.cli import main
from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.errors import OutputError
from gnss_ins.io.output import RunFolder, StagedFiles, target_name
from gnss_ins.sim.simulate import simulate, write_simulation


@pytest.fixture(scope="module")
def drives(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A short simulated city drive and circles drive (bags, truth)."""
    root = tmp_path_factory.mktemp("outputs")
    city = write_simulation(
        simulate(resolve_sim_config("city", duration_s=90.0, seed=4)), root / "city"
    )
    circles = write_simulation(
        simulate(resolve_sim_config("circles", duration_s=100.0, seed=4)), root / "c"
    )
    return {"city": city["bag"], "truth": city["truth_csv"], "circles": circles["bag"]}


def _commands(d: dict[str, Path], out: Path) -> dict[str, list[str]]:
    return {
        "baseline": ["baseline", str(d["city"]), "--calib-from", str(d["circles"]), "-o", str(out)],
        "smooth": ["smooth", str(d["city"]), "--no-baseline", "--quiet", "-o", str(out)],
        "simulate": ["simulate", "--duration", "40", "-o", str(out)],
        "calibrate": ["calibrate", str(d["circles"]), "-o", str(out / "calib.json")],
        "calibrate --plots": [
            "calibrate",
            str(d["circles"]),
            "-o",
            str(out.parent / "calib.json"),
            "--plots",
            str(out),
        ],
    }


def _one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if not ln.startswith("  [")]  # progress lines
    assert len(lines) == 1 and lines[0].startswith("gnss-ins: "), err
    return lines[0] + "\n"


def _no_staging_left(folder: Path) -> None:
    assert [p.name for p in folder.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("target", ["file", "/dev/null"])
@pytest.mark.parametrize("command", ["baseline", "smooth", "simulate", "demo"])
def test_output_folder_that_is_a_file(
    command: str, target: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = Path(target) if target == "/dev/null" else tmp_path / "taken.txt"
    if target == "file":
        out.write_text("mine")
    argv = {
        "baseline": ["baseline", "x.bag", "-o", str(out)],
        "smooth": ["smooth", "x.bag", "-o", str(out)],
        "simulate": ["simulate", "-o", str(out)],
        "demo": ["demo", "-o", str(out)],
    }[command]
    err = _one_line_exit_2(argv, capsys)
    assert "is not a folder" in err
    if target == "file":
        assert out.read_text() == "mine"
    _no_staging_left(tmp_path)


def test_calibrate_onto_dev_null_or_a_folder(
    drives: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for out in ("/dev/null", str(tmp_path)):
        err = _one_line_exit_2(
            ["calibrate", str(drives["circles"]), "-o", out, "--overwrite"], capsys
        )
        assert "not a regular file" in err
    taken = tmp_path / "taken"
    taken.write_text("mine")
    err = _one_line_exit_2(
        [
            "calibrate",
            str(drives["circles"]),
            "-o",
            str(tmp_path / "c.json"),
            "--plots",
            str(taken),
        ],
        capsys,
    )
    assert "is not a folder" in err and taken.read_text() == "mine"


def _enospc_on_staged_writes(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every text file written into a staging folder fails as on a full disk."""
    original = Path.write_text

    def full(self: Path, *args: Any, **kwargs: Any) -> int:
        if ".partial" in str(self):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full)


@pytest.mark.parametrize("command", ["baseline", "smooth", "simulate", "calibrate"])
def test_full_disk_leaves_no_half_written_output(
    command: str,
    drives: dict[str, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "run"
    if command == "calibrate":
        out.mkdir()
    _enospc_on_staged_writes(monkeypatch)
    err = _one_line_exit_2(_commands(drives, out)[command], capsys)
    assert "no space left on the device" in err and "nothing was written" in err
    if command == "calibrate":
        assert list(out.iterdir()) == []
    else:
        assert not out.exists()
    _no_staging_left(tmp_path)


def test_calibrate_plots_onto_a_full_disk(
    drives: dict[str, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    import gnss_ins.report.figures

    def full(fig: Any, path: Path, dpi: int = 100) -> Path:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(gnss_ins.report.figures, "save_figure", full)
    plots = tmp_path / "plots"
    err = _one_line_exit_2(_commands(drives, plots)["calibrate --plots"], capsys)
    assert "no space left" in err
    assert not (tmp_path / "calib.json").exists()  # neither output is left half-done
    assert not (plots / "calibration.png").exists()
    _no_staging_left(tmp_path)


def _read_only(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: Any, **kwargs: Any) -> str:
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), kwargs.get("dir"))

    monkeypatch.setattr(gnss_ins.io.output.tempfile, "mkdtemp", refuse)


@pytest.mark.parametrize("command", ["baseline", "smooth", "simulate", "calibrate"])
def test_read_only_file_system_fails_before_the_work(
    command: str,
    drives: dict[str, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "run"
    out.mkdir()
    _read_only(monkeypatch)
    err = _one_line_exit_2(_commands(drives, out)[command], capsys)
    assert "read-only" in err
    assert list(out.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_unwritable_folder(
    drives: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:  # pragma: no cover (CI runs as root here)
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        err = _one_line_exit_2(_commands(drives, locked / "run")["simulate"], capsys)
        assert "permission denied" in err
    finally:
        locked.chmod(0o755)


def test_a_failed_overwrite_keeps_the_previous_run(
    drives: dict[str, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = tmp_path / "sim"
    argv = _commands(drives, out)["simulate"]
    assert main(argv) == 0
    before = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    _enospc_on_staged_writes(monkeypatch)
    _one_line_exit_2([*argv, "--overwrite", "--seed", "9"], capsys)
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == before
    _no_staging_left(tmp_path)


def test_run_folder_helper(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with RunFolder(out, marker="summary.json") as f, f.writing() as stage:
        (stage / "summary.json").write_text("{}")
        assert not out.exists()  # nothing in place until the block ends
    assert (out / "summary.json").read_text() == "{}"
    with pytest.raises(OutputError, match=r"not empty.*--overwrite"), RunFolder(out):
        pass  # pragma: no cover
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    mine = RunFolder(tmp_path / "mine", overwrite=True, marker="summary.json")
    with pytest.raises(OutputError, match=r"holds no summary\.json"), mine:
        pass  # pragma: no cover
    with pytest.raises(RuntimeError), RunFolder(out, overwrite=True, marker="summary.json") as f:
        (f.path / "summary.json").write_text("new")
        raise RuntimeError("boom")
    assert (out / "summary.json").read_text() == "{}"  # the previous run is untouched
    with StagedFiles([tmp_path / "a.json"]) as s, s.writing() as tmp:
        tmp[0].write_text("1")
    assert (tmp_path / "a.json").read_text() == "1"
    with pytest.raises(OutputError, match="exists already"), StagedFiles([tmp_path / "a.json"]):
        pass  # pragma: no cover
    _no_staging_left(tmp_path)


def test_a_staging_folder_is_named_after_its_target(tmp_path: Path) -> None:
    stage = gnss_ins.io.output._stage_beside(tmp_path / "run.v2")
    assert stage.name.endswith(".partial") and target_name(stage) == "run.v2"
    assert target_name(tmp_path / "run") == "run"
    assert target_name(tmp_path / ".run.partial") == ".run.partial"  # not mkdtemp's form

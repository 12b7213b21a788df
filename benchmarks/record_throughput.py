"""Recorder throughput and CPU: the numbers quoted in the drivers issue's note.

Two measurements, each with the real command (``python -m gnss_ins.cli record``) in a
child process reading a pseudo-terminal, and an emulated VN-100 (drivers.emulator) in this
process writing ``$VNYMR`` lines paced by the wire time at 921600 baud (8N1: at most ~755
lines of 122 bytes a second; the pty itself has no baud rate):

1. Throughput: for each rate (ascending), record ``--seconds`` and check the bag holds
   exactly the first n lines the sensor sent (none lost, none repeated, in order), that
   the sensor never had to drop a line because the host did not read (its 2048-byte output
   buffer; the pty's own buffer comes first), and that the recorder dropped nothing. The
   result is the highest rate that passes.
2. CPU at 40 Hz: the recorder's user + system time (from /proc/<pid>/stat) over a window
   that starts after its start-up (imports), divided by the window's wall time.

Usage::

    .venv/bin/python benchmarks/record_throughput.py                # 60 s a rate
    .venv/bin/python benchmarks/record_throughput.py --seconds 10 --rates 200 400 600
    .venv/bin/python benchmarks/record_throughput.py --rates --unpaced 1000 2000  # no pacing

``--unpaced`` rates are written as fast as the pty takes them (no wire time), which finds the
recorder's own limit beyond what a 921600-baud link can carry. Exit status 1 when the paced
search ends below 400 Hz.

Lines: the real VN-100 lines of ``../shared/data/real/freecode23-2024-03-24/circles``
when present (6001 of them, cycled), else synthetic ones.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from drivers.emulator import LineEmulator, PtyPort, Vn100Model  # noqa: E402
from gnss_ins.io.lines import format_vnymr  # noqa: E402

REAL = ROOT.parent / "shared" / "data" / "real" / "freecode23-2024-03-24" / "circles"
BAUD = 921600
CLK_TCK = os.sysconf("SC_CLK_TCK")


def vnymr_lines() -> list[bytes]:
    if (REAL / "circle_imu.bag").exists():
        from gnss_ins.io.load import load_recording

        rec = load_recording([REAL / "circle_imu.bag"], require=("imu",))
        if rec.imu is not None:
            return [line.encode() for line in rec.imu.raw]
    return [
        format_vnymr(
            (k * 0.01, 0.5, -1.0), (0.2, 0.1, -0.4), (0.1, 0.2, -9.8), (1e-3, 0.0, k * 1e-6)
        ).encode()
        for k in range(6000)
    ]


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a live process."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


@dataclass
class Run:
    rate_hz: float
    seconds: float
    sent: int
    recorded: int
    exact_prefix: bool
    sensor_dropped: int
    recorder_dropped: dict[str, int]
    gaps: int
    cpu_percent: float
    ok: bool


def read_bag_lines(path: Path) -> list[str]:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        conns = [c for c in reader.connections if c.topic == "/imu/raw"]
        return [
            str(getattr(reader.deserialize(d, c.msgtype), "line"))  # noqa: B009 (typed as object)
            for c, _, d in reader.messages(conns)
        ]


def record_once(lines: list[bytes], rate_hz: float, seconds: float, pacing: bool) -> Run:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.bag"
        port = PtyPort(Path(tmp) / "imu")
        model = Vn100Model(baud=BAUD, adof_hz=rate_hz)
        emu = LineEmulator(port, model=model, stream_lines=lines, autostart=False, pacing=pacing)
        emu.start()
        cmd = [sys.executable, "-m", "gnss_ins.cli", "record", "--imu", port.path]
        cmd += ["--imu-baud", str(BAUD), "-o", str(out), "--duration", str(seconds)]
        cmd += ["--status", "off"]
        child = subprocess.Popen(
            cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        while not port.host_configured():  # the recorder opened the port: start the sensor
            if child.poll() is not None:
                raise SystemExit(f"the recorder exited early: {child.communicate()}")
            time.sleep(0.005)
        emu.begin()
        time.sleep(min(2.0, seconds / 4))  # start-up done: measure from here
        t1, c1 = time.monotonic(), cpu_s(child.pid)
        t2, c2 = t1, c1
        while child.poll() is None:
            try:
                t2, c2 = time.monotonic(), cpu_s(child.pid)
            except (FileNotFoundError, ProcessLookupError, IndexError):
                break
            time.sleep(0.05)
        stdout, stderr = child.communicate()
        emu.stop()
        emu.join(5.0)
        port.close()
        if child.returncode != 0:
            raise SystemExit(f"the recorder failed ({child.returncode}): {stderr}\n{stdout}")
        sent = [b.decode().strip() for b in emu.sent]
        got = read_bag_lines(out)
        summary = stdout
        dropped: dict[str, int] = {}
        for line in summary.splitlines():
            if line.strip().startswith("dropped:") and "none" not in line:
                for part in line.split(":", 1)[1].split(","):
                    kind, n = part.split()
                    dropped[kind] = int(n)
        gaps = next(
            (
                int(line.split()[1])
                for line in summary.splitlines()
                if line.strip().startswith("gaps:")
            ),
            -1,
        )
        exact = got == sent[: len(got)]
        # Lines written after the recorder stopped reading are not losses: compare only
        # what the sensor dropped while the recorder was reading.
        ok = exact and emu.dropped == 0 and not dropped and len(got) > 0.9 * rate_hz * seconds
        cpu = 100.0 * (c2 - c1) / max(t2 - t1, 1e-9)
        return Run(
            rate_hz, seconds, len(sent), len(got), exact, emu.dropped, dropped, gaps, cpu, ok
        )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="recording length a rate")
    parser.add_argument(
        "--rates",
        type=float,
        nargs="*",
        default=[100, 200, 400, 500, 600, 700, 750],
        help="VNYMR rates to try, Hz (ascending; none: skip)",
    )
    parser.add_argument(
        "--cpu-seconds", type=float, default=None, help="40 Hz run (default: --seconds)"
    )
    parser.add_argument(
        "--unpaced",
        type=float,
        nargs="*",
        metavar="HZ",
        help="also try these rates without wire pacing (the recorder's own limit)",
    )
    parser.add_argument("--json", type=Path, help="write the results here as JSON")
    args = parser.parse_args()

    lines = vnymr_lines()
    print(f"{len(lines)} distinct VNYMR lines; pty paced at {BAUD} baud; {args.seconds:g} s a rate")
    runs: list[Run] = []
    best = 0.0
    for rate in args.rates:
        run = record_once(lines, rate, args.seconds, pacing=True)
        runs.append(run)
        print(
            f"  {rate:6.0f} Hz: sent {run.sent:6d}, recorded {run.recorded:6d}, exact prefix "
            f"{run.exact_prefix}, sensor dropped {run.sensor_dropped}, recorder dropped "
            f"{run.recorder_dropped or 'none'}, gaps {run.gaps}, CPU {run.cpu_percent:5.1f} % "
            f"-> {'ok' if run.ok else 'FAIL'}",
            flush=True,
        )
        if not run.ok:
            break
        best = rate
    unpaced: list[Run] = []
    if args.unpaced:
        for rate in args.unpaced:
            run = record_once(lines, rate, args.seconds, pacing=False)
            unpaced.append(run)
            print(
                f"  unpaced {rate:6.0f} Hz: recorded {run.recorded}, ok {run.ok}, "
                f"CPU {run.cpu_percent:.1f} %"
            )
            if not run.ok:
                break
    cpu_run = record_once(lines, 40.0, args.cpu_seconds or args.seconds, pacing=True)
    if args.rates:
        print(f"highest rate with zero drops at {BAUD} baud: {best:g} Hz (target >= 400 Hz)")
    print(
        f"recorder CPU at 40 Hz: {cpu_run.cpu_percent:.1f} % of one core "
        f"({cpu_run.recorded} lines in {cpu_run.seconds:g} s, exact {cpu_run.exact_prefix})"
    )
    if args.json:
        args.json.write_text(
            json.dumps(
                {
                    "baud": BAUD,
                    "best_rate_hz": best,
                    "runs": [asdict(r) for r in runs],
                    "unpaced": [asdict(r) for r in unpaced],
                    "cpu_40hz": asdict(cpu_run),
                },
                indent=2,
            )
        )
    return 0 if best >= 400 or not args.rates else 1


if __name__ == "__main__":
    sys.exit(main())

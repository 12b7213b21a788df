"""Choosing streams: a wrong topic names itself and what exists; FILE:TOPIC for equal topics."""

from __future__ import annotations

from pathlib import Path

import pytest

from gnss_ins.cli import main
from gnss_ins.errors import InputError, TopicError
from gnss_ins.io.load import load_recording
from gnss_ins.runs.inspect import inspect_inputs
from tests.bagfactory import lab_rows, write_lab_bag


def test_a_wrong_imu_topic_names_it_and_lists_the_topics(tmp_path: Path) -> None:
    """Before: "no IMU stream ... add the file that holds it"."""
    path = write_lab_bag(tmp_path / "drive.bag", lab_rows())
    with pytest.raises(
        TopicError,
        match=r"--imu-topic /nothere: no imu stream on topic /nothere in .*drive\.bag; the topics "
        r"there are: .*drive\.bag:/gps \(gps_driver/msg/Customgps\).*/imu \(vn_driver/msg/Vector",
    ):
        load_recording([path], topics={"imu": "/nothere"})


def test_inspect_honours_the_topic_options(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = lab_rows()
    bag.imu_topics = ("/imu", "/imu2")
    path = write_lab_bag(tmp_path / "two.bag", bag)
    report = inspect_inputs([path], topics={"imu": "/imu2"})
    (only,) = report["inputs"]
    assert [s["topic"] for s in only["streams"] if s["role"] == "imu"] == ["/imu2"]
    assert any(
        t.endswith("/imu (vn_driver/msg/Vectornav, imu not chosen)") for t in only["other_topics"]
    )
    assert main(["inspect", str(path), "--imu-topic", "/nothere"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert (
        "--imu-topic /nothere: no imu stream on topic /nothere" in err
        and "two.bag:/imu2 (vn_driver/msg/Vectornav, imu not chosen)" in err
    )


def test_the_same_gps_topic_in_two_files(tmp_path: Path) -> None:
    a = write_lab_bag(tmp_path / "a.bag", lab_rows())
    only_gps = lab_rows()
    only_gps.imu = []
    b = write_lab_bag(tmp_path / "b.bag", only_gps)
    with pytest.raises(
        TopicError,
        match=r"2 candidate gps streams: .*choose one with --gps-topic FILE:TOPIC "
        r"\(e\.g\. --gps-topic .*a\.bag:/gps\)",
    ):
        load_recording([a, b])
    rec = load_recording([a, b], topics={"gps": f"{b}:/gps"})
    gps = rec.report.stream("gps")
    assert gps is not None and gps.source == str(b)
    assert f"{a}:/gps (gps_driver/msg/Customgps, gps not chosen)" in rec.report.other_topics
    with pytest.raises(
        InputError, match=r"--gps-topic c\.bag:/gps: c\.bag is not one of the inputs"
    ):
        load_recording([a, b], topics={"gps": "c.bag:/gps"})
    with pytest.raises(TopicError, match=r"--gps-topic .*b\.bag:/fix: no gps stream on topic /fix"):
        load_recording([a, b], topics={"gps": f"{b}:/fix"})
    # inspect reads each file alone: the choice applies to its file only
    report = inspect_inputs([a, b], topics={"gps": f"{b}:/gps"})
    assert [s["role"] for s in report["inputs"][1]["streams"]] == ["gps"]


def test_inspect_a_wrong_topic_that_leaves_nothing(tmp_path: Path) -> None:
    """A GPS-only file and a wrong --gps-topic: the topic named, not "no stream in ..."."""
    only_gps = lab_rows()
    only_gps.imu = []
    path = write_lab_bag(tmp_path / "gps.bag", only_gps)
    with pytest.raises(
        TopicError,
        match=r"--gps-topic /nothere: no gps stream on topic /nothere in .*gps\.bag; the topics "
        r"there are: .*gps\.bag:/gps \(gps_driver/msg/Customgps, gps not chosen\)",
    ):
        inspect_inputs([path], topics={"gps": "/nothere"})

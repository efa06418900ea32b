"""QGC WPL (through mavwp) and TOML mission files, with their error line numbers."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from pymavlink import mavwp

from autopilot.supervisor import Mission
from autopilot.trajectory import Waypoint
from depthpilot.dialect import mavlink
from depthpilot.missions import (
    MissionItem,
    MissionResult,
    decode_items,
    home_item,
    speed_item,
    surface_item,
    waypoint_item,
)
from ground.mission_files import (
    MissionFileError,
    describe,
    load_mission_file,
    load_qgc_wpl,
    load_toml,
    loads_toml,
    save_qgc_wpl,
)

DOCS = Path(__file__).resolve().parents[1] / "docs" / "missions.md"

QGC_TEXT = """QGC WPL 110
0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.000000\t1
1\t0\t2\t178\t0\t0.3\t-1\t0\t0\t0\t0\t1
2\t0\t3\t16\t10\t0\t0\t0\t47.397742\t8.545594\t-5.000000\t1
3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1
"""


def test_qgc_wpl_file_as_mavproxy_writes_it(tmp_path: Path) -> None:
    path = tmp_path / "dive.waypoints"
    path.write_text(QGC_TEXT)
    items = load_qgc_wpl(path)
    assert [(i.seq, i.frame, i.command) for i in items] == [
        (0, 0, 16), (1, 2, 178), (2, 3, 16), (3, 3, 21)]
    assert items[0].x == 473977420 and items[0].y == 85455940
    mission = Mission.from_legs(decode_items(items, 50.0))
    rate = items[1].param2  # float32(0.3)
    assert rate == pytest.approx(0.3)
    assert mission.waypoints == (Waypoint(depth_m=5.0, hold_s=10.0, rate_m_s=rate),
                                 Waypoint(depth_m=0.0, rate_m_s=rate))


def test_wpl_written_by_mavwp_reads_back_equal(tmp_path: Path) -> None:
    items = [
        MissionItem(seq=0, frame=mavlink.MAV_FRAME_GLOBAL, command=16, current=1, x=-353632620, y=1491652370,
                    z=584.0),
        speed_item(1, 0.25),
        waypoint_item(2, 2.3, 12.5),
        MissionItem(seq=3, frame=mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT, command=19, param1=30.0,
                    param4=math.nan, x=-353632620, y=1491652370, z=-7.125),
        MissionItem(seq=4, frame=mavlink.MAV_FRAME_LOCAL_NED, command=16, x=12345, y=-20000, z=1.5),
        surface_item(5),
    ]
    path = tmp_path / "out.waypoints"
    save_qgc_wpl(items, path)
    text = path.read_text()
    assert text.startswith("QGC WPL 110\n") and text.count("\n") == 7
    assert "-35.363262\t149.165237" in text
    again = load_qgc_wpl(path)
    assert again == items
    loader = mavwp.MAVWPLoader()  # and mavwp itself reads it
    assert loader.load(str(path)) == 6
    assert [describe(i) for i in again[2:4]] == [
        "2: waypoint depth 2.30 m hold 12.5 s (MAV_FRAME_LOCAL_NED)",
        "3: loiter depth 7.12 m hold 30 s (MAV_FRAME_GLOBAL_RELATIVE_ALT)"]


@pytest.mark.parametrize(("body", "line", "fragment"), [
    ("0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n# a comment\n\n1\t0\t1\t16\t0\t0\t0\t0\t0\t0\t2\n", 5,
     "11 values"),
    ("0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n1\t0\t1\t16\tten\t0\t0\t0\t0\t0\t2\t1\n", 3, "ten"),
    ("0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n1\t0\t1\t16\t0\t0\t0\t0\t0\t0\t2\t1\n"
     "2\t0\t1\t22\t0\t0\t0\t0\t0\t0\t2\t1\n", 4, "MAV_MISSION_UNSUPPORTED"),
    ("0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n\n1\t0\t1\t16\t0\t0\t0\t0\t0\t0\t80\t1\n", 4,
     "MAV_MISSION_DENIED"),
    ("0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n1\t0\t1\t16\t0\t0\t0\t0\t0\t0\tnan\t1\n", 3,
     "MAV_MISSION_INVALID_PARAM7"),
    ("0\t1\t0\t16\t0\t0\t0\t0\t0\t0\t0\t1\n1\t0\t300\t16\t0\t0\t0\t0\t0\t0\t1\t1\n", 3, "frame"),
])
def test_bad_wpl_names_file_and_line(tmp_path: Path, body: str, line: int, fragment: str) -> None:
    path = tmp_path / "bad.waypoints"
    path.write_text("QGC WPL 110\n" + body)
    with pytest.raises(MissionFileError) as info:
        load_qgc_wpl(path, depth_limit_m=50.0)
    assert info.value.line == line
    assert str(info.value).startswith(f"{path}:{line}: ")
    assert fragment in str(info.value)


def test_wpl_header_and_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "x.txt"
    path.write_text("QGC WPL 999\n")
    with pytest.raises(MissionFileError, match=r"x\.txt:1: Unsupported waypoint format"):
        load_qgc_wpl(path)
    with pytest.raises(MissionFileError) as info:
        load_qgc_wpl(tmp_path / "missing.waypoints")
    assert info.value.line is None and "missing.waypoints" in str(info.value)


def _docs_toml() -> str:
    (block,) = re.findall(r"```toml\n(.*?)```", DOCS.read_text(), re.S)
    return block


def test_docs_toml_example_parses() -> None:
    items = loads_toml(_docs_toml())
    assert [i.command for i in items] == [16, 178, 16, 19, 21]
    assert all(i.frame == mavlink.MAV_FRAME_LOCAL_NED for i in items[2:])
    assert items[0] == home_item()
    mission = Mission.from_legs(decode_items(items, 10.0))
    rate = items[1].param2
    assert rate == pytest.approx(0.3)
    assert mission.waypoints == (Waypoint(depth_m=2.0, hold_s=10.0, rate_m_s=rate),
                                 Waypoint(depth_m=5.0, hold_s=30.0, rate_m_s=rate),
                                 Waypoint(depth_m=0.0, rate_m_s=rate))


def test_toml_file_and_dispatch(tmp_path: Path) -> None:
    path = tmp_path / "m.toml"
    path.write_text('[mission]\n[[mission.item]]\nkind = "waypoint"\ndepth_m = 3\n')
    assert load_toml(path) == [home_item(), waypoint_item(1, 3.0)]
    assert load_mission_file(path) == load_toml(path)
    wpl = tmp_path / "m.waypoints"
    save_qgc_wpl(load_toml(path), wpl)
    assert load_mission_file(wpl) == load_toml(path)


HEAD = '[mission]\n\n[[mission.item]]\nkind = "waypoint"\ndepth_m = 1.0\n\n'  # lines 1-6


@pytest.mark.parametrize(("text", "line", "fragment"), [
    (HEAD + '[[mission.item]]\nkind = "waypoint"\ndepth_m = = 2\n', 9, "TOML syntax"),
    (HEAD + '[[mission.item]]\nkind = "dive"\ndepth_m = 2.0\n', 8, "mission.item[1]: kind 'dive'"),
    (HEAD + '[[mission.item]]\nkind = "loiter"\ndepth_m = 2.0\n', 7, "missing hold_s"),
    (HEAD + '[[mission.item]]\nkind = "waypoint"\n\ndepth_m = 2.0\nhold = 3\n', 11, "unknown key 'hold'"),
    (HEAD + '[[mission.item]]\nkind = "waypoint"\ndepth_m = "2"\n', 9, "must be a number"),
    (HEAD + '[[mission.item]]\nkind = "waypoint"\ndepth_m = 2.0\nhold_s = -1.0\n', 10, "INVALID_PARAM1"),
    (HEAD + '[[mission.item]]\nkind = "speed"\nrate_m_s = 0\n', 9, "INVALID_PARAM2"),
    (HEAD + '[[mission.item]]\nkind = "waypoint"\ndepth_m = nan\n', 9, "INVALID_PARAM7"),
    (HEAD + '[[mission.item]]\nkind = "waypoint"\ndepth_m = 60.0\n', 9, "MAV_MISSION_DENIED"),
    ('[mission]\nitem = [{kind = "waypoint", depth_m = 1.0}, {kind = "surface", x = 1}]\n', None,
     "mission.item[1]: unknown key 'x'"),
    ('[mission]\n', None, "no [[mission.item]]"),
    ('[missions]\n', None, "unknown top-level key"),
])
def test_bad_toml_names_file_line_and_item(text: str, line: int | None, fragment: str) -> None:
    with pytest.raises(MissionFileError) as info:
        loads_toml(text, "dive.toml", depth_limit_m=50.0)
    assert info.value.line == line
    prefix = "dive.toml" if line is None else f"dive.toml:{line}"
    assert str(info.value).startswith(prefix + ": ")
    assert fragment in str(info.value)


def test_toml_depth_limit_is_optional() -> None:
    text = HEAD + '[[mission.item]]\nkind = "waypoint"\ndepth_m = 60.0\n'
    assert loads_toml(text)[2].z == 60.0
    with pytest.raises(MissionFileError) as info:
        loads_toml(text, depth_limit_m=50.0)
    assert MissionResult.DENIED.mav_name in str(info.value)

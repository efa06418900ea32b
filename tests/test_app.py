"""The autopilot process class on injected in-memory links (its own dispatch, nothing patched):
a mission is saved before it is installed, so a failed save refuses the upload and changes nothing."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from autopilot.app import AutopilotApp, AutopilotOptions
from autopilot.config import AutopilotConfig
from autopilot.mission_store import load_mission_file
from depthpilot.dialect import encoder
from depthpilot.frames import FrameParser
from depthpilot.link import MavEndpoint, MemoryTransport
from depthpilot.missions import MissionResult, home_item, waypoint_item
from depthpilot.wire import AUTOPILOT_COMPID, GROUND_COMPID, GROUND_SYSID

SYSID = 1


class _Vehicle:
    def __init__(self, mission_file: Path) -> None:
        self.sim = MemoryTransport()
        self.gcs = MemoryTransport(keep=64)
        self.link = MavEndpoint(self.gcs, sysid=SYSID, compid=AUTOPILOT_COMPID)
        options = AutopilotOptions(sim_url="memory", sysid=SYSID, mission_file=mission_file)
        self.app = AutopilotApp(AutopilotConfig(), options,
                                sim_link=MavEndpoint(self.sim, sysid=SYSID, compid=AUTOPILOT_COMPID),
                                ground_links=[self.link])
        self.mav = encoder(GROUND_SYSID, GROUND_COMPID)
        self.replies = FrameParser(encoder(0, 0))

    def send(self, msg: Any) -> list[Any]:
        self.gcs.sent.clear()
        self.gcs.inject(msg.pack(self.mav))
        self.app.run_once(0.0)
        return [m for frame in self.gcs.sent for m in self.replies.parse(frame)]

    def upload(self, depths: list[float]) -> int:
        items = [home_item(), *(waypoint_item(i + 1, d, 1.0) for i, d in enumerate(depths))]
        replies = self.send(self.mav.mission_count_encode(SYSID, AUTOPILOT_COMPID, len(items), 0))
        for item in items:
            replies = self.send(item.to_message(self.mav, SYSID, AUTOPILOT_COMPID))
        (ack,) = [m for m in replies if m.get_type() == "MISSION_ACK"]
        self.texts = [m.text for m in replies if m.get_type() == "STATUSTEXT"]
        return int(ack.type)


def test_a_mission_is_saved_then_installed(tmp_path: Path) -> None:
    vehicle = _Vehicle(tmp_path / "mission-1.json")
    assert vehicle.upload([2.0, 3.0]) == MissionResult.ACCEPTED
    assert len(load_mission_file(tmp_path / "mission-1.json")) == 3
    mission = vehicle.app.core.mission
    assert mission is not None and [w.depth_m for w in mission.waypoints] == [2.0, 3.0]


def test_a_failed_save_refuses_the_upload_and_changes_nothing(tmp_path: Path) -> None:
    path = tmp_path / "state" / "mission-1.json"
    path.parent.mkdir()
    vehicle = _Vehicle(path)
    assert vehicle.upload([2.0]) == MissionResult.ACCEPTED
    before = (vehicle.app.missions.items, vehicle.app.core.mission, path.read_bytes())
    path.parent.rename(tmp_path / "gone")  # the state directory vanishes: the write fails (ENOENT)
    assert vehicle.upload([4.0, 5.0]) == MissionResult.ERROR
    after = (vehicle.app.missions.items, vehicle.app.core.mission, (tmp_path / "gone" / path.name).read_bytes())
    assert after == before
    # The vehicle says why on the wire, and still answers requests.
    assert len(vehicle.texts) == 1 and "not saved" in vehicle.texts[0]
    reply = vehicle.send(vehicle.mav.mission_request_list_encode(SYSID, AUTOPILOT_COMPID, 0))
    assert [m.count for m in reply if m.get_type() == "MISSION_COUNT"] == [2]

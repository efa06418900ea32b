"""Mission items, the vehicle's MissionServer and the ground client, on simulated time."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Any

import pytest

from autopilot.mission_protocol import MissionServer
from autopilot.supervisor import Mission
from autopilot.trajectory import Waypoint
from depthpilot.dialect import mavlink
from depthpilot.missions import (
    MissionItem,
    MissionItemError,
    MissionLeg,
    MissionResult,
    decode_items,
    home_item,
    items_from_legs,
    speed_item,
    surface_item,
    waypoint_item,
)
from ground import mission_client
from ground.mission_client import MissionClientError, Target

VEHICLE = (1, 1)


def items_to_mission(items: Sequence[MissionItem], limit_m: float, *, from_seq: int = 1) -> Mission:
    """What the autopilot installs for ``items`` (decoded by the contract, flown as waypoints)."""
    return Mission.from_legs(decode_items(items, limit_m, from_seq=from_seq))
GCS = (255, 190)
LIMIT_M = 50.0
NAV_WAYPOINT = mavlink.MAV_CMD_NAV_WAYPOINT
REL_ALT_INT = mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def sample_items() -> list[MissionItem]:
    """Home with a position, speed, LOCAL_NED waypoint, relative-alt loiter, waypoint, surface."""
    return [
        MissionItem(seq=0, frame=mavlink.MAV_FRAME_GLOBAL, command=NAV_WAYPOINT, current=1,
                    x=473977420, y=85455940, z=488.0),
        speed_item(1, 0.25),
        waypoint_item(2, 2.5, 10.0),
        MissionItem(seq=3, frame=REL_ALT_INT, command=mavlink.MAV_CMD_NAV_LOITER_TIME, param1=30.0,
                    param4=math.nan, x=473977420, y=85455940, z=-4.0),
        waypoint_item(4, 1.0, 0.5),
        surface_item(5),
    ]


class Vehicle:
    """The commit callback of a vehicle with a depth limit, recording the mission in force."""

    def __init__(self) -> None:
        self.mission: Mission | None = None
        self.commits = 0

    def commit(self, items: tuple[MissionItem, ...]) -> None:
        mission = items_to_mission(items, LIMIT_M)
        self.mission = mission if items else None
        self.commits += 1


def make_server(vehicle: Vehicle, *, timeout_s: float = 1.0, retries: int = 5) -> MissionServer:
    return MissionServer(mavlink.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1]),
                         system_id=VEHICLE[0], component_id=VEHICLE[1], commit=vehicle.commit,
                         timeout_s=timeout_s, retries=retries)


class LossyChannel:
    """Frames through a faulty wire: drop, duplicate, or hold back (reorder) every k-th frame."""

    def __init__(self, *, drop_every: int = 0, dup_every: int = 0, swap_every: int = 0) -> None:
        self.drop_every, self.dup_every, self.swap_every = drop_every, dup_every, swap_every
        self.count = 0
        self.held: list[bytes] = []

    def push(self, frame: bytes) -> list[bytes]:
        self.count += 1
        n = self.count
        if self.drop_every and n % self.drop_every == 0:
            return []
        out = [frame, frame] if self.dup_every and n % self.dup_every == 0 else [frame]
        released, self.held = self.held, []
        if self.swap_every and n % self.swap_every == 0:
            self.held = out  # delivered after the next frame
            return released
        return out + released

    def flush(self) -> list[bytes]:
        released, self.held = self.held, []
        return released


class SimNet:
    """The ground end of a simulated link to a MissionServer; recv advances simulated time."""

    def __init__(self, server: MissionServer, *, step_s: float = 0.05, drop_types: Sequence[str] = (),
                 **faults: int) -> None:
        self.server = server
        self.now_s = 0.0
        self.step_s = step_s
        self.gcs_mav = mavlink.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])
        self.up, self.down = LossyChannel(**faults), LossyChannel(**faults)
        self._up_parser, self._down_parser = mavlink.MAVLink(None), mavlink.MAVLink(None)
        self.inbox: deque[Any] = deque()
        self.sent: list[str] = []
        self.received: list[str] = []
        self.drop_once = set(drop_types)

    def clock(self) -> float:
        return self.now_s

    def send(self, msg: Any) -> None:
        self.sent.append(msg.get_type())
        for frame in self.up.push(msg.pack(self.gcs_mav)):
            self._to_vehicle(frame)

    def _to_vehicle(self, frame: bytes) -> None:
        for msg in self._up_parser.parse_buffer(frame) or []:
            for out in self.server.handle(msg, self.now_s):
                self._to_ground(out)

    def _to_ground(self, msg: Any) -> None:
        self.received.append(msg.get_type())
        if msg.get_type() in self.drop_once:
            self.drop_once.discard(msg.get_type())
            return
        for frame in self.down.push(msg.pack(self.server.mav)):
            self.inbox.extend(self._down_parser.parse_buffer(frame) or [])

    def recv(self, timeout_s: float) -> Any | None:
        end_s = self.now_s + timeout_s
        while not self.inbox:
            if self.now_s >= end_s:
                return None
            self.now_s = min(end_s, self.now_s + self.step_s)
            for frame in self.up.flush():
                self._to_vehicle(frame)
            for frame in self.down.flush():
                self.inbox.extend(self._down_parser.parse_buffer(frame) or [])
            for out in self.server.tick(self.now_s):
                self._to_ground(out)
        return self.inbox.popleft()


def net_and_vehicle(**faults: Any) -> tuple[SimNet, Vehicle]:
    vehicle = Vehicle()
    return SimNet(make_server(vehicle), **faults), vehicle


def client_kwargs(net: SimNet) -> dict[str, Any]:
    return {"target": Target(*VEHICLE), "timeout_s": 1.0,
            "retries": 5, "clock": net.clock}


def wire(msg: Any, src: tuple[int, int] = GCS) -> Any:
    """``msg`` as received: packed by ``src`` and parsed back."""
    (parsed,) = mavlink.MAVLink(None).parse_buffer(msg.pack(mavlink.MAVLink(None, src[0], src[1])))
    return parsed


GCS_MAV = mavlink.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])


# -- items ----------------------------------------------------------------------------------------


def test_items_to_mission_maps_commands_frames_and_speed() -> None:
    mission = items_to_mission(sample_items(), LIMIT_M)
    assert mission == Mission(waypoints=(
        Waypoint(depth_m=2.5, hold_s=10.0, rate_m_s=0.25),
        Waypoint(depth_m=4.0, hold_s=30.0, rate_m_s=0.25),  # relative altitude -4 m = 4 m deep
        Waypoint(depth_m=1.0, hold_s=0.5, rate_m_s=0.25),
        Waypoint(depth_m=0.0, hold_s=0.0, rate_m_s=0.25),  # NAV_LAND surfaces
    ), start_depth_m=None)
    # Home (seq 0) is not flown even though it is a NAV_WAYPOINT at 488 m "altitude".
    assert len(mission.waypoints) == 4
    # Starting at item 4 keeps the earlier DO_CHANGE_SPEED.
    assert items_to_mission(sample_items(), LIMIT_M, from_seq=4).waypoints == (
        Waypoint(depth_m=1.0, hold_s=0.5, rate_m_s=0.25), Waypoint(depth_m=0.0, rate_m_s=0.25))


def _bad(seq: int, **fields: Any) -> list[MissionItem]:
    items = [home_item(), waypoint_item(1, 2.0, 1.0)]
    base = {"seq": seq, "frame": mavlink.MAV_FRAME_LOCAL_NED, "command": NAV_WAYPOINT, "z": 3.0}
    base.update(fields)
    return [*items, MissionItem(**base)]


@pytest.mark.parametrize(("items", "result"), [
    (_bad(2, z=math.nan), MissionResult.INVALID_PARAM7),
    (_bad(2, z=math.inf), MissionResult.INVALID_PARAM7),
    (_bad(2, z=50.5), MissionResult.DENIED),
    (_bad(2, frame=REL_ALT_INT, z=-50.5), MissionResult.DENIED),
    (_bad(2, z=-0.5), MissionResult.INVALID_PARAM7),
    (_bad(2, param1=math.nan), MissionResult.INVALID_PARAM1),
    (_bad(2, param1=-1.0), MissionResult.INVALID_PARAM1),
    (_bad(2, command=mavlink.MAV_CMD_NAV_TAKEOFF), MissionResult.UNSUPPORTED),
    (_bad(2, frame=mavlink.MAV_FRAME_LOCAL_ENU), MissionResult.UNSUPPORTED_FRAME),
    (_bad(2, frame=mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT), MissionResult.UNSUPPORTED_FRAME),
    (_bad(2, frame=REL_ALT_INT, x=91 * 10**7, z=-1.0), MissionResult.INVALID_PARAM5_X),
    (_bad(2, frame=REL_ALT_INT, y=-181 * 10**7, z=-1.0), MissionResult.INVALID_PARAM6_Y),
    (_bad(2, command=mavlink.MAV_CMD_DO_CHANGE_SPEED, frame=mavlink.MAV_FRAME_MISSION, param2=0.0),
     MissionResult.INVALID_PARAM2),
    (_bad(2, command=mavlink.MAV_CMD_DO_CHANGE_SPEED, frame=mavlink.MAV_FRAME_MISSION, param2=math.nan),
     MissionResult.INVALID_PARAM2),
    (_bad(3), MissionResult.INVALID_SEQUENCE),
    (_bad(2, mission_type=mavlink.MAV_MISSION_TYPE_FENCE), MissionResult.UNSUPPORTED),
])
def test_items_to_mission_refuses_with_the_matching_result(items: list[MissionItem],
                                                           result: MissionResult) -> None:
    with pytest.raises(MissionItemError) as info:
        items_to_mission(items, LIMIT_M)
    assert info.value.result is result
    assert info.value.seq == 2
    assert result.mav_name in str(info.value)


def test_unused_nan_params_and_home_contents_are_not_checked() -> None:
    items = [MissionItem(seq=0, frame=99, command=0, z=math.nan),
             MissionItem(seq=1, frame=mavlink.MAV_FRAME_LOCAL_NED, command=NAV_WAYPOINT, param2=math.inf,
                         param4=math.nan, z=3.0)]
    assert items_to_mission(items, LIMIT_M).waypoints == (Waypoint(depth_m=3.0),)


def test_item_fields_are_float32_and_nan_compares_equal() -> None:
    item = waypoint_item(1, 2.3, 0.1)
    assert item.z == pytest.approx(2.3, abs=1e-6) and item.z != 2.3
    assert item == waypoint_item(1, 2.3, 0.1)
    with_nan = MissionItem(seq=1, frame=1, command=16, param4=math.nan)
    assert with_nan == MissionItem(seq=1, frame=1, command=16, param4=math.nan)
    assert with_nan != MissionItem(seq=1, frame=1, command=16, param4=0.0)
    assert hash(with_nan) == hash(MissionItem(seq=1, frame=1, command=16, param4=math.nan))
    with pytest.raises(MissionItemError):
        MissionItem(seq=1, frame=256, command=16)
    assert MissionItem.from_message(wire(item.to_message(GCS_MAV, 1, 1))) == item


def test_legacy_item_scales_position_by_frame() -> None:
    item = sample_items()[3]
    legacy = wire(item.to_legacy_message(GCS_MAV, 1, 1))
    back = MissionItem.from_message(legacy)
    assert back.z == item.z and back.param1 == item.param1
    assert abs(back.x - item.x) <= 20 and abs(back.y - item.y) <= 20  # float32 degrees: ~1e-6 deg
    nan_x = mavlink.MAVLink_mission_item_message(1, 1, 3, REL_ALT_INT, NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                                 math.nan, 0.0, -1.0, 0)
    with pytest.raises(MissionItemError) as info:
        MissionItem.from_message(nan_x)
    assert info.value.result is MissionResult.INVALID_PARAM5_X


def test_legs_to_items_round_trip() -> None:
    legs = (MissionLeg(seq=1, depth_m=2.0, hold_s=5.0), MissionLeg(seq=2, depth_m=4.5, rate_m_s=0.25),
            MissionLeg(seq=3, depth_m=1.0, hold_s=2.0, rate_m_s=0.25),
            MissionLeg(seq=4, depth_m=0.0, rate_m_s=0.5))
    items = items_from_legs(legs)
    commands = [i.command for i in items]
    assert commands == [NAV_WAYPOINT, NAV_WAYPOINT, mavlink.MAV_CMD_DO_CHANGE_SPEED, NAV_WAYPOINT,
                        NAV_WAYPOINT, mavlink.MAV_CMD_DO_CHANGE_SPEED, NAV_WAYPOINT]
    assert [i.seq for i in items] == list(range(7))
    decoded = decode_items(items, LIMIT_M)
    assert [(leg.depth_m, leg.hold_s, leg.rate_m_s) for leg in decoded] == [
        (leg.depth_m, leg.hold_s, leg.rate_m_s) for leg in legs]
    assert [leg.seq for leg in decoded] == [1, 3, 4, 6]  # renumbered around the speed items
    with pytest.raises(ValueError, match="default rate"):
        items_from_legs((MissionLeg(seq=1, depth_m=1.0, rate_m_s=0.2), MissionLeg(seq=2, depth_m=2.0)))


# -- server and client over a faulty link ----------------------------------------------------------


@pytest.mark.parametrize("faults", [
    {},
    {"drop_every": 3},
    {"drop_every": 4},
    {"dup_every": 2},
    {"swap_every": 3},
    {"drop_every": 7, "dup_every": 5, "swap_every": 3},
    {"drop_every": 2},
])
def test_upload_then_download_round_trip_over_a_faulty_link(faults: dict[str, int]) -> None:
    net, vehicle = net_and_vehicle(**faults)
    items = sample_items()
    mission_client.upload(net, net.gcs_mav, items, **client_kwargs(net))
    assert net.server.items == tuple(items)
    assert vehicle.mission == items_to_mission(items, LIMIT_M)
    assert vehicle.commits == 1
    assert net.server.current_seq == 1
    assert not net.server.uploading
    downloaded = mission_client.download(net, net.gcs_mav, **client_kwargs(net))
    assert downloaded == items
    assert downloaded[3].x == 473977420 and math.isnan(downloaded[3].param4)
    if "drop_every" in faults:
        assert net.now_s > 0.0  # lost frames cost timeouts
    if faults:  # the faults had an effect: time lost (drops, held frames) or items re-requested
        assert net.now_s > 0.0 or net.received.count("MISSION_REQUEST_INT") > len(items)
    # The simulated time stays within what the retries allow.
    assert net.now_s < 2 * len(items) * 6 * 1.0


def test_lost_final_ack_is_repeated_when_the_last_item_is_resent() -> None:
    net, vehicle = net_and_vehicle(drop_types=["MISSION_ACK"])
    mission_client.upload(net, net.gcs_mav, sample_items(), **client_kwargs(net))
    assert net.received.count("MISSION_ACK") == 2
    assert net.sent.count("MISSION_ITEM_INT") == len(sample_items()) + 1
    assert net.now_s == pytest.approx(1.0)
    assert vehicle.commits == 1


@pytest.mark.parametrize(("bad", "result"), [
    (MissionItem(seq=2, frame=1, command=NAV_WAYPOINT, z=math.nan), MissionResult.INVALID_PARAM7),
    (MissionItem(seq=2, frame=1, command=NAV_WAYPOINT, z=LIMIT_M + 1.0), MissionResult.DENIED),
    (MissionItem(seq=2, frame=1, command=mavlink.MAV_CMD_NAV_TAKEOFF, z=1.0), MissionResult.UNSUPPORTED),
    (MissionItem(seq=2, frame=mavlink.MAV_FRAME_BODY_FRD, command=NAV_WAYPOINT, z=1.0),
     MissionResult.UNSUPPORTED_FRAME),
])
def test_invalid_upload_keeps_the_old_mission(bad: MissionItem, result: MissionResult) -> None:
    net, vehicle = net_and_vehicle(drop_every=5)
    good = sample_items()
    mission_client.upload(net, net.gcs_mav, good, **client_kwargs(net))
    old_mission = vehicle.mission
    net.server.current_seq = 4
    with pytest.raises(MissionClientError) as info:
        mission_client.upload(net, net.gcs_mav, [home_item(), waypoint_item(1, 1.0), bad],
                              **client_kwargs(net))
    assert info.value.result == result
    assert result.mav_name in str(info.value) and "\n" not in str(info.value)
    assert net.server.items == tuple(good)
    assert vehicle.mission is old_mission
    assert net.server.current_seq == 4
    assert mission_client.download(net, net.gcs_mav, **client_kwargs(net)) == good


def test_clear_and_set_current() -> None:
    net, vehicle = net_and_vehicle()
    kwargs = client_kwargs(net)
    mission_client.upload(net, net.gcs_mav, sample_items(), **kwargs)
    mission_client.set_current(net, net.gcs_mav, 5, **kwargs)
    assert net.server.current_seq == 5
    for seq in (6, 7):
        with pytest.raises(MissionClientError, match="MAV_MISSION_INVALID_SEQUENCE") as info:
            mission_client.set_current(net, net.gcs_mav, seq, **kwargs)
        assert info.value.result == MissionResult.INVALID_SEQUENCE
    assert net.server.current_seq == 5
    assert net.now_s == 0.0  # refusals are immediate, not timeouts
    mission_client.set_current(net, net.gcs_mav, 0, **kwargs)  # home stands for the first item
    assert net.server.current_seq == 0
    mission_client.clear(net, net.gcs_mav, VEHICLE, clock=net.clock)  # a plain (sysid, compid) target
    assert net.server.items == () and vehicle.mission is None and net.server.current_seq == 0
    assert mission_client.download(net, net.gcs_mav, **kwargs) == []
    with pytest.raises(MissionClientError, match="no mission"):
        mission_client.set_current(net, net.gcs_mav, 1, **kwargs)


def test_server_retries_then_gives_up_keeping_the_old_mission() -> None:
    vehicle = Vehicle()
    server = make_server(vehicle, timeout_s=0.5, retries=3)
    server._items = tuple(sample_items())  # a mission already in force
    out = server.handle(wire(GCS_MAV.mission_count_encode(1, 1, 3)), 10.0)
    assert [(m.get_type(), m.seq, m.target_system) for m in out] == [("MISSION_REQUEST_INT", 0, 255)]
    requests = []
    for step in range(1, 41):  # 10.05 ... 12.0 s
        now_s = 10.0 + 0.05 * step
        for msg in server.tick(now_s):
            requests.append((round(now_s, 2), msg.get_type(), getattr(msg, "seq", None),
                             getattr(msg, "type", None)))
    # A partner of unknown flavour: each retry alternates (docs/missions.md, "Clients without MISSION_INT").
    assert requests[:3] == [(10.5, "MISSION_REQUEST", 0, None), (11.0, "MISSION_REQUEST_INT", 0, None),
                            (11.5, "MISSION_REQUEST", 0, None)]
    assert requests[-1] == (12.0, "MISSION_ACK", None, MissionResult.OPERATION_CANCELLED)
    assert len(requests) == 5  # 3 re-requests, STATUSTEXT, ACK
    assert requests[3][1] == "STATUSTEXT"
    assert server.items == tuple(sample_items()) and not server.uploading and vehicle.commits == 0
    # A late item is ignored.
    assert server.handle(wire(waypoint_item(0, 1.0).to_message(GCS_MAV, 1, 1)), 12.1) == []


def test_progress_restarts_the_retry_budget() -> None:
    server = make_server(Vehicle(), timeout_s=1.0, retries=1)
    server.handle(wire(GCS_MAV.mission_count_encode(1, 1, 2)), 0.0)
    assert [m.get_type() for m in server.tick(1.0)] == ["MISSION_REQUEST"]  # alternated: flavour unknown
    out = server.handle(wire(home_item().to_message(GCS_MAV, 1, 1)), 1.5)
    assert [(m.get_type(), m.seq) for m in out] == [("MISSION_REQUEST_INT", 1)]  # the item fixed INT
    assert [m.get_type() for m in server.tick(2.5)] == ["MISSION_REQUEST_INT"]
    assert [m.get_type() for m in server.tick(3.5)] == ["STATUSTEXT", "MISSION_ACK"]


def test_out_of_order_and_duplicate_items_are_ignored_and_re_requested() -> None:
    vehicle = Vehicle()
    server = make_server(vehicle)
    items = [home_item(), waypoint_item(1, 2.0), waypoint_item(2, 3.0)]

    def send(msg: Any) -> list[tuple[str, int | None]]:
        out = server.handle(wire(msg), 0.0)
        return [(m.get_type(), getattr(m, "seq", getattr(m, "type", None))) for m in out]

    assert send(GCS_MAV.mission_count_encode(1, 1, 3)) == [("MISSION_REQUEST_INT", 0)]
    assert send(GCS_MAV.mission_count_encode(1, 1, 3)) == [("MISSION_REQUEST_INT", 0)]  # duplicate count
    assert send(items[1].to_message(GCS_MAV, 1, 1)) == []  # already re-requested 0
    assert send(items[0].to_message(GCS_MAV, 1, 1)) == [("MISSION_REQUEST_INT", 1)]
    assert send(items[0].to_message(GCS_MAV, 1, 1)) == [("MISSION_REQUEST_INT", 1)]  # duplicate: re-request
    assert send(items[2].to_message(GCS_MAV, 1, 1)) == []  # ahead: at most one re-request per item
    assert send(items[1].to_legacy_message(GCS_MAV, 1, 1)) == [("MISSION_REQUEST_INT", 2)]  # legacy accepted
    assert send(items[2].to_message(GCS_MAV, 1, 1)) == [("MISSION_ACK", MissionResult.ACCEPTED)]
    assert server.items == tuple(items) and vehicle.commits == 1


def test_addressing_mission_type_and_busy_server() -> None:
    server = make_server(Vehicle())
    other_vehicle = wire(GCS_MAV.mission_count_encode(2, 1, 3))
    other_component = wire(GCS_MAV.mission_count_encode(1, 42, 3))
    assert server.handle(other_vehicle, 0.0) == [] and server.handle(other_component, 0.0) == []
    fence = server.handle(wire(GCS_MAV.mission_count_encode(1, 1, 3, mavlink.MAV_MISSION_TYPE_FENCE)), 0.0)
    assert [(m.get_type(), m.type, m.mission_type) for m in fence] == [
        ("MISSION_ACK", MissionResult.UNSUPPORTED, mavlink.MAV_MISSION_TYPE_FENCE)]
    broadcast = server.handle(wire(GCS_MAV.mission_count_encode(0, 0, 3)), 0.0)
    assert [m.get_type() for m in broadcast] == ["MISSION_REQUEST_INT"]
    assert server.uploading
    intruder = server.handle(wire(GCS_MAV.mission_count_encode(1, 1, 2), src=(254, 190)), 0.0)
    assert [(m.get_type(), m.type, m.target_system) for m in intruder] == [
        ("MISSION_ACK", MissionResult.DENIED, 254)]
    too_many = server.handle(wire(GCS_MAV.mission_count_encode(1, 1, 5000)), 0.0)
    assert [(m.get_type(), m.type) for m in too_many] == [("MISSION_ACK", MissionResult.NO_SPACE)]


def test_download_requests_out_of_range_and_legacy() -> None:
    server = make_server(Vehicle())
    server._items = tuple(sample_items())
    count = server.handle(wire(GCS_MAV.mission_request_list_encode(1, 1)), 0.0)
    assert [(m.get_type(), m.count) for m in count] == [("MISSION_COUNT", 6)]
    (bad,) = server.handle(wire(GCS_MAV.mission_request_int_encode(1, 1, 6)), 0.0)
    assert (bad.get_type(), bad.type) == ("MISSION_ACK", MissionResult.INVALID_SEQUENCE)
    (legacy,) = server.handle(wire(GCS_MAV.mission_request_encode(1, 1, 2)), 0.0)
    assert legacy.get_type() == "MISSION_ITEM" and legacy.z == pytest.approx(2.5)


class DeadLink:
    """A link on which nothing ever answers; recv lets simulated time pass."""

    def __init__(self) -> None:
        self.now_s = 0.0
        self.sent: list[str] = []

    def send(self, msg: Any) -> None:
        self.sent.append(msg.get_type())

    def recv(self, timeout_s: float) -> Any | None:
        self.now_s += timeout_s
        return None


@pytest.mark.parametrize(("operation", "first"), [
    ("upload", "MISSION_COUNT"), ("download", "MISSION_REQUEST_LIST"), ("clear", "MISSION_CLEAR_ALL"),
    ("set_current", "MISSION_SET_CURRENT")])
def test_client_times_out_after_its_retries(operation: str, first: str) -> None:
    link = DeadLink()
    extra: dict[str, dict[str, Any]] = {"upload": {"items": sample_items()}, "set_current": {"seq": 2}}
    args = extra.get(operation, {})
    with pytest.raises(MissionClientError, match="timeout") as info:
        getattr(mission_client, operation)(link, GCS_MAV, **args, timeout_s=0.5, retries=3,
                                           clock=lambda: link.now_s)
    assert info.value.result is None
    assert link.sent.count(first) == 4
    assert link.now_s == pytest.approx(4 * 0.5)
    assert "\n" not in str(info.value) and "4 tries" in str(info.value)
    if operation == "upload":
        assert link.sent[-1] == "MISSION_ACK"  # cancels the vehicle's side


def test_client_gives_up_when_the_vehicle_goes_silent_mid_upload() -> None:
    net, vehicle = net_and_vehicle()
    net.server.retries = 2
    items = sample_items()
    sent = []

    class Cut:
        """Forward the first four ground messages, then nothing."""

        def send(self, msg: Any) -> None:
            sent.append(msg.get_type())
            if len(sent) <= 4:
                net.send(msg)

        def recv(self, timeout_s: float) -> Any | None:
            return net.recv(timeout_s)

    with pytest.raises(MissionClientError, match="MAV_MISSION_OPERATION_CANCELLED") as info:
        mission_client.upload(Cut(), net.gcs_mav, items, **client_kwargs(net))
    assert info.value.result == MissionResult.OPERATION_CANCELLED  # the server gave up first
    assert net.server.items == () and vehicle.commits == 0 and not net.server.uploading
    assert net.now_s == pytest.approx(3 * 1.0)  # 1 request + 2 re-requests, 1 s each
    assert set(sent[4:]) == {"MISSION_ITEM_INT"}  # the client kept answering the re-requests


def test_client_refuses_misnumbered_items() -> None:
    with pytest.raises(MissionClientError, match="seq"):
        mission_client.upload(DeadLink(), GCS_MAV, [waypoint_item(1, 1.0)])


def test_the_ground_client_answers_a_float_request_with_mission_item_int() -> None:
    """The vehicle's first MISSION_REQUEST_INT lost: its retry is a MISSION_REQUEST (float). Our
    client answers it with MISSION_ITEM_INT, as QGC and MAVProxy do, so global x/y stay exact."""
    net, _ = net_and_vehicle(drop_types=("MISSION_REQUEST_INT",))
    items = sample_items()
    mission_client.upload(net, net.gcs_mav, items, **client_kwargs(net))
    assert "MISSION_REQUEST" in net.received
    assert "MISSION_ITEM" not in net.sent and net.sent.count("MISSION_ITEM_INT") == len(items)
    assert net.server.items == tuple(items)
    assert net.server.items[3].x == 473977420  # degE7, exact

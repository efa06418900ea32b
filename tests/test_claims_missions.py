"""The mission protocol's error paths as docs/missions.md states them, on the I/O-free
:class:`~autopilot.mission_protocol.MissionServer` with injected time: partial lists refused,
MISSION_COUNT(0) clears, a non-accepting MISSION_ACK cancels the upload, and the download
snapshot (kept until the ACK or ``timeout_s * (retries + 1)`` of silence)."""

from __future__ import annotations

from typing import Any

import pytest

from autopilot.mission_protocol import MissionServer
from depthpilot.dialect import mavlink
from depthpilot.missions import MissionItem, MissionResult, home_item, speed_item, surface_item, waypoint_item

VEHICLE = (1, 1)
GCS = (255, 190)
OTHER = (254, 190)
MISSION = mavlink.MAV_MISSION_TYPE_MISSION
TIMEOUT_S, RETRIES = 1.0, 5
SNAPSHOT_S = TIMEOUT_S * (RETRIES + 1)
"""How long a download snapshot survives silence (docs/missions.md)."""

OLD = (home_item(), speed_item(1, 0.5), waypoint_item(2, 2.0, 5.0), waypoint_item(3, 5.0, 5.0),
       waypoint_item(4, 1.0, 2.0), surface_item(5))
NEW = (home_item(), waypoint_item(1, 7.0, 1.0), waypoint_item(2, 8.0, 1.0))


class Recorder:
    """The commit callback: accepts everything and records every list it was given."""

    def __init__(self) -> None:
        self.commits: list[tuple[MissionItem, ...]] = []

    def commit(self, items: tuple[MissionItem, ...]) -> None:
        self.commits.append(items)


def make_server(recorder: Recorder, items: tuple[MissionItem, ...] = OLD) -> MissionServer:
    return MissionServer(mavlink.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1]),
                         system_id=VEHICLE[0], component_id=VEHICLE[1], commit=recorder.commit,
                         timeout_s=TIMEOUT_S, retries=RETRIES, items=items)


def wire(msg: Any, src: tuple[int, int] = GCS) -> Any:
    """``msg`` as the vehicle receives it: packed by ``src`` and parsed back."""
    (parsed,) = mavlink.MAVLink(None).parse_buffer(msg.pack(mavlink.MAVLink(None, src[0], src[1])))
    return parsed


def mav_of(src: tuple[int, int]) -> mavlink.MAVLink:
    return mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])


def ack(result: MissionResult, to: tuple[int, int] = GCS) -> tuple[Any, ...]:
    return ("MISSION_ACK", to[0], to[1], int(result), MISSION)


def request(seq: int, to: tuple[int, int] = GCS) -> tuple[Any, ...]:
    return ("MISSION_REQUEST_INT", to[0], to[1], seq, MISSION)


def item_reply(item: MissionItem, to: tuple[int, int] = GCS) -> tuple[Any, ...]:
    return ("MISSION_ITEM_INT", to[0], to[1], item.seq, item.command, item.frame, item.z)


def summary(msgs: list[Any]) -> list[tuple[Any, ...]]:
    """Every message returned, reduced to the fields that identify it."""
    out: list[tuple[Any, ...]] = []
    for m in msgs:
        kind = m.get_type()
        if kind == "MISSION_ACK":
            out.append((kind, m.target_system, m.target_component, m.type, m.mission_type))
        elif kind == "MISSION_REQUEST_INT":
            out.append((kind, m.target_system, m.target_component, m.seq, m.mission_type))
        elif kind == "MISSION_ITEM_INT":
            out.append((kind, m.target_system, m.target_component, m.seq, m.command, m.frame, m.z))
        elif kind == "MISSION_COUNT":
            out.append((kind, m.target_system, m.target_component, m.count, m.mission_type))
        elif kind == "MISSION_CURRENT":
            out.append((kind, m.seq, m.total))
        else:
            out.append((kind,))
    return out


def upload(server: MissionServer, items: tuple[MissionItem, ...], now_s: float,
           src: tuple[int, int] = GCS) -> list[tuple[Any, ...]]:
    """A complete, loss-free upload; returns the vehicle's last answer."""
    mav = mav_of(src)
    assert summary(server.handle(wire(mav.mission_count_encode(1, 1, len(items), MISSION), src), now_s)) == [
        request(0, src)]
    out: list[tuple[Any, ...]] = []
    for item in items:
        out = summary(server.handle(wire(item.to_message(mav, 1, 1), src), now_s))
    return out


# -- partial lists --------------------------------------------------------------------------------


@pytest.mark.timeout(10)
def test_partial_lists_are_refused_unsupported_and_change_nothing() -> None:
    recorder = Recorder()
    server = make_server(recorder)
    server.current_seq = 3
    gcs = mav_of(GCS)
    # Between an upload's MISSION_COUNT and its first item (the upload must survive them).
    assert summary(server.handle(wire(gcs.mission_count_encode(1, 1, 3, MISSION)), 0.0)) == [request(0)]
    write = wire(gcs.mission_write_partial_list_encode(1, 1, 1, 2, MISSION))
    read = wire(gcs.mission_request_partial_list_encode(1, 1, 1, 2, MISSION))
    assert summary(server.handle(write, 0.1)) == [ack(MissionResult.UNSUPPORTED)]
    assert summary(server.handle(read, 0.2)) == [ack(MissionResult.UNSUPPORTED)]
    other = mav_of(OTHER)
    assert summary(server.handle(wire(other.mission_write_partial_list_encode(1, 1, 0, 5, MISSION), OTHER),
                                 0.3)) == [ack(MissionResult.UNSUPPORTED, OTHER)]
    assert server.items == OLD and server.current_seq == 3 and recorder.commits == []
    assert server.uploading
    # The upload in progress goes on from item 0 and completes.
    for seq, item in enumerate(NEW[:-1]):
        assert summary(server.handle(wire(item.to_message(gcs, 1, 1)), 0.4)) == [request(seq + 1)]
    assert summary(server.handle(wire(NEW[-1].to_message(gcs, 1, 1)), 0.5)) == [ack(MissionResult.ACCEPTED)]
    assert server.items == NEW and recorder.commits == [NEW] and server.current_seq == 1


# -- MISSION_COUNT(0) -----------------------------------------------------------------------------


@pytest.mark.timeout(10)
def test_mission_count_zero_clears_the_mission() -> None:
    recorder = Recorder()
    server = make_server(recorder)
    server.current_seq = 4
    out = server.handle(wire(mav_of(GCS).mission_count_encode(1, 1, 0, MISSION)), 0.0)
    assert summary(out) == [ack(MissionResult.ACCEPTED)]
    assert server.items == () and recorder.commits == [()]
    assert not server.uploading and server.current_seq == 0
    assert summary([server.mission_current_message()]) == [("MISSION_CURRENT", 0, 65535)]
    # A download now reports the empty list.
    listed = server.handle(wire(mav_of(GCS).mission_request_list_encode(1, 1, MISSION)), 0.1)
    assert summary(listed) == [("MISSION_COUNT", GCS[0], GCS[1], 0, MISSION)]


@pytest.mark.timeout(10)
def test_mission_count_zero_during_an_upload_clears_and_ends_it() -> None:
    recorder = Recorder()
    server = make_server(recorder)
    gcs = mav_of(GCS)
    assert summary(server.handle(wire(gcs.mission_count_encode(1, 1, 3, MISSION)), 0.0)) == [request(0)]
    assert summary(server.handle(wire(NEW[0].to_message(gcs, 1, 1)), 0.1)) == [request(1)]
    assert summary(server.handle(wire(gcs.mission_count_encode(1, 1, 0, MISSION)), 0.2)) == [
        ack(MissionResult.ACCEPTED)]
    assert server.items == () and recorder.commits == [()] and not server.uploading
    assert server.tick(0.2 + 10 * TIMEOUT_S) == []  # nothing re-requested later
    assert summary(server.handle(wire(NEW[1].to_message(gcs, 1, 1)), 20.0)) == []


# -- a non-accepting MISSION_ACK from the uploader -----------------------------------------------


@pytest.mark.timeout(10)
def test_a_non_accepting_ack_from_the_uploader_cancels_its_upload() -> None:
    recorder = Recorder()
    server = make_server(recorder)
    gcs, other = mav_of(GCS), mav_of(OTHER)
    assert summary(server.handle(wire(gcs.mission_count_encode(1, 1, 3, MISSION)), 0.0)) == [request(0)]
    assert summary(server.handle(wire(NEW[0].to_message(gcs, 1, 1)), 0.1)) == [request(1)]
    # Another station's refusal and the uploader's own ACCEPTED do not cancel it.
    cancel = mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert server.handle(wire(other.mission_ack_encode(1, 1, cancel, MISSION), OTHER), 0.2) == []
    assert server.handle(wire(gcs.mission_ack_encode(1, 1, mavlink.MAV_MISSION_ACCEPTED, MISSION)), 0.25) == []
    assert server.uploading
    # The uploader's non-accepting ACK does.
    assert server.handle(wire(gcs.mission_ack_encode(1, 1, cancel, MISSION)), 0.3) == []
    assert not server.uploading
    assert summary(server.handle(wire(NEW[1].to_message(gcs, 1, 1)), 0.4)) == []  # a later item: ignored
    assert summary(server.handle(wire(NEW[2].to_message(gcs, 1, 1)), 0.5)) == []  # even the last one
    assert server.tick(0.5 + 10 * TIMEOUT_S) == []  # no re-request, no ACK: the upload is gone
    assert server.items == OLD and recorder.commits == [] and server.current_seq == 1
    # Another station may now upload (it would have been DENIED during the upload), from item 0.
    two = (home_item(), waypoint_item(1, 3.0))
    assert upload(server, two, 20.0, src=OTHER) == [ack(MissionResult.ACCEPTED, OTHER)]
    assert server.items == two and recorder.commits == [two]


@pytest.mark.timeout(10)
def test_another_station_is_denied_while_an_upload_runs() -> None:
    """The contrast for the test above: without the cancel, a second uploader is refused."""
    server = make_server(Recorder())
    gcs, other = mav_of(GCS), mav_of(OTHER)
    assert summary(server.handle(wire(gcs.mission_count_encode(1, 1, 3, MISSION)), 0.0)) == [request(0)]
    assert summary(server.handle(wire(other.mission_count_encode(1, 1, 2, MISSION), OTHER), 0.1)) == [
        ack(MissionResult.DENIED, OTHER)]


# -- the download snapshot ------------------------------------------------------------------------


def _download_start(server: MissionServer, now_s: float) -> None:
    gcs = mav_of(GCS)
    assert summary(server.handle(wire(gcs.mission_request_list_encode(1, 1, MISSION)), now_s)) == [
        ("MISSION_COUNT", GCS[0], GCS[1], len(OLD), MISSION)]
    assert summary(server.handle(wire(gcs.mission_request_int_encode(1, 1, 0, MISSION)), now_s)) == [
        item_reply(OLD[0])]


def _ask(server: MissionServer, seq: int, now_s: float, src: tuple[int, int] = GCS) -> list[tuple[Any, ...]]:
    return summary(server.handle(wire(mav_of(src).mission_request_int_encode(1, 1, seq, MISSION), src), now_s))


@pytest.mark.timeout(10)
def test_a_download_keeps_serving_its_snapshot_until_its_ack() -> None:
    server = make_server(Recorder())
    _download_start(server, 0.0)
    assert upload(server, NEW, 1.0, src=OTHER) == [ack(MissionResult.ACCEPTED, OTHER)]
    assert server.items == NEW
    # The downloading station still gets the old list, item by item, past the new list's end.
    assert _ask(server, 2, 1.5) == [item_reply(OLD[2])]
    assert _ask(server, 4, 1.6) == [item_reply(OLD[4])]
    # Anyone else is served the items in force.
    assert _ask(server, 1, 1.7, OTHER) == [item_reply(NEW[1], OTHER)]
    assert _ask(server, 4, 1.8, OTHER) == [ack(MissionResult.INVALID_SEQUENCE, OTHER)]
    assert _ask(server, 5, 1.9) == [item_reply(OLD[5])]
    # The downloader's ACK ends the snapshot: from now on it sees the new mission.
    accepted = mav_of(GCS).mission_ack_encode(1, 1, mavlink.MAV_MISSION_ACCEPTED, MISSION)
    assert server.handle(wire(accepted), 2.0) == []
    assert _ask(server, 1, 2.1) == [item_reply(NEW[1])]
    assert _ask(server, 4, 2.2) == [ack(MissionResult.INVALID_SEQUENCE)]


@pytest.mark.timeout(10)
def test_a_download_snapshot_expires_after_its_silence_budget() -> None:
    server = make_server(Recorder())
    _download_start(server, 0.0)
    assert upload(server, NEW, 0.5, src=OTHER) == [ack(MissionResult.ACCEPTED, OTHER)]
    assert _ask(server, 3, 3.0) == [item_reply(OLD[3])]  # last word from the downloader at 3 s
    # Silence counts from the last request, not from MISSION_REQUEST_LIST (expiry would be at 6 s).
    just_before = 3.0 + SNAPSHOT_S - 0.25
    assert server.tick(just_before) == []
    assert _ask(server, 4, just_before) == [item_reply(OLD[4])]  # still the snapshot; renews it
    expiry = just_before + SNAPSHOT_S
    assert server.tick(expiry - 0.125) == []
    assert _ask(server, 1, expiry - 0.125) == [item_reply(OLD[1])]
    expiry = expiry - 0.125 + SNAPSHOT_S
    assert server.tick(expiry) == []
    # Expired: served from the items in force.
    assert _ask(server, 1, expiry) == [item_reply(NEW[1])]
    assert _ask(server, 4, expiry) == [ack(MissionResult.INVALID_SEQUENCE)]


@pytest.mark.timeout(10)
def test_the_snapshot_deadline_holds_for_handle_alone() -> None:
    server = make_server(Recorder())
    _download_start(server, 0.0)
    assert upload(server, NEW, 0.5, src=OTHER) == [ack(MissionResult.ACCEPTED, OTHER)]
    # The time is injected with every message: 6 s of silence later the snapshot is gone.
    assert _ask(server, 1, SNAPSHOT_S + 1.0) == [item_reply(NEW[1])]

"""Vehicle side of the MAVLink mission protocol, I/O-free: messages in, messages out, time injected.

:class:`MissionServer` answers uploads (MISSION_COUNT -> MISSION_REQUEST(_INT) per item ->
MISSION_ACK), downloads (MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST(_INT) ->
MISSION_ITEM(_INT)), MISSION_CLEAR_ALL and MISSION_SET_CURRENT for MAV_MISSION_TYPE_MISSION.
Fence and rally lists exist and are always empty (downloads get MISSION_COUNT 0, uploads are
refused UNSUPPORTED, clears accepted); MAV_MISSION_TYPE_ALL clears the mission.
Its ``mav`` only builds messages; the caller sends what :meth:`~MissionServer.handle` and
:meth:`~MissionServer.tick` return. An upload is committed only once complete, through the
``commit`` callback, which validates the items (raising :class:`MissionItemError` to refuse,
answered with its result code) and installs them; a refused, timed-out or cancelled upload leaves
the previous mission in force.

Uploads request with MISSION_REQUEST_INT, and fall back to the legacy MISSION_REQUEST for
clients that only speak float (:class:`Flavour`): a timeout retry alternates the two unless the
partner is known to use INT; the first item received fixes the flavour for the rest of the
upload, and each partner's flavour is remembered for its next upload. Behaviour in detail:
docs/missions.md ("Protocol", "Clients without MISSION_INT").
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from depthpilot.dialect import mavlink
from depthpilot.missions import HOME_SEQ, NO_MISSION_TOTAL, MissionItem, MissionItemError, MissionResult
from depthpilot.wire import Severity, addressed_to, statustext_bytes

REFUSAL_TEXT_EVERY_S = 1.0
"""At most one 'no item N to make current' STATUSTEXT per second."""

CommitFn = Callable[[tuple[MissionItem, ...]], None]
"""Validate and install a complete item list (empty for a clear); raise MissionItemError to refuse."""

Partner = tuple[int, int]
"""(system id, component id) of a ground station."""

_MISSION = mavlink.MAV_MISSION_TYPE_MISSION
_ALL = mavlink.MAV_MISSION_TYPE_ALL
_EMPTY_TYPES = frozenset({mavlink.MAV_MISSION_TYPE_FENCE, mavlink.MAV_MISSION_TYPE_RALLY})
"""Mission types whose list this vehicle has, always empty (capability bits not declared)."""
MAX_REMEMBERED_PARTNERS = 64
"""Partners whose upload flavour is remembered; the least recently seen one is forgotten first."""


class Flavour(enum.Enum):
    """The message pair an upload's items travel in."""

    INT = enum.auto()
    """MISSION_REQUEST_INT -> MISSION_ITEM_INT (x/y as int32)."""
    FLOAT = enum.auto()
    """Legacy MISSION_REQUEST -> MISSION_ITEM (x/y as float32, scaled by frame)."""

    @property
    def other(self) -> Flavour:
        return Flavour.FLOAT if self is Flavour.INT else Flavour.INT

    @classmethod
    def of(cls, msg: Any) -> Flavour:
        """The flavour of a MISSION_REQUEST(_INT) or MISSION_ITEM(_INT)."""
        return cls.INT if msg.get_type().endswith("_INT") else cls.FLOAT


@dataclass(kw_only=True, slots=True)
class _Upload:
    partner: Partner
    count: int
    flavour: Flavour
    """Flavour of the requests sent (the last one sent was in this flavour)."""
    alternate: bool
    """Whether a timeout retry switches flavour (False once the partner's flavour is known)."""
    items: list[MissionItem] = field(default_factory=list)
    deadline_s: float = 0.0
    retries_left: int = 0
    rerequested: int = -1  # expected seq already re-requested after a stray item
    switched_on_nack: bool = False  # a MISSION_ACK UNSUPPORTED already made us switch flavour


@dataclass(frozen=True, kw_only=True, slots=True)
class _Finished:
    partner: Partner
    count: int
    result: MissionResult


@dataclass(kw_only=True, slots=True)
class _Download:
    partner: Partner
    items: tuple[MissionItem, ...]
    deadline_s: float


class MissionServer:
    """Mission storage and protocol state machine of one vehicle component."""

    def __init__(self, mav: mavlink.MAVLink, *, system_id: int, component_id: int, commit: CommitFn,
                 timeout_s: float = 1.0, retries: int = 5, max_items: int = 1000,
                 items: tuple[MissionItem, ...] = ()) -> None:
        if not timeout_s > 0:
            raise ValueError("timeout_s must be > 0")
        if retries < 0:
            raise ValueError("retries must be >= 0")
        self.mav = mav
        self.system_id = system_id
        self.component_id = component_id
        self.timeout_s = timeout_s
        self.retries = retries
        self.max_items = max_items
        self._commit = commit
        self._items = tuple(items)
        self._current_seq = self._first_seq()
        self._upload: _Upload | None = None
        self._finished: _Finished | None = None
        self._download: _Download | None = None
        self._refusal_text_s = -math.inf
        self._flavours: dict[Partner, Flavour] = {}
        """Upload flavour per partner, from its last completed upload or its download requests."""

    # -- state --------------------------------------------------------------------------------

    @property
    def items(self) -> tuple[MissionItem, ...]:
        """The items in force (as last uploaded, home included)."""
        return self._items

    @property
    def uploading(self) -> bool:
        return self._upload is not None

    @property
    def current_seq(self) -> int:
        """Current item: 1 after an upload of two or more items, 0 with no flyable item."""
        return self._current_seq

    @current_seq.setter
    def current_seq(self, seq: int) -> None:
        if not self._valid_current(seq):
            raise ValueError(f"no mission item {seq} to make current")
        self._current_seq = seq

    def _first_seq(self) -> int:
        return 1 if len(self._items) > 1 else 0

    def _valid_current(self, seq: int) -> bool:
        """An item after home, or home itself standing for the first item (PX4 numbers missions
        without a home item, so its users, and MAVSDK, restart a mission with item 0)."""
        return len(self._items) > 1 and HOME_SEQ <= seq < len(self._items)

    def flavour_of(self, partner: Partner) -> Flavour | None:
        """The flavour the next upload from ``partner`` starts with if known (None: INT, alternating)."""
        return self._flavours.get(partner)

    def _remember(self, partner: Partner, flavour: Flavour) -> None:
        self._flavours.pop(partner, None)
        self._flavours[partner] = flavour
        while len(self._flavours) > MAX_REMEMBERED_PARTNERS:
            del self._flavours[next(iter(self._flavours))]

    def mission_current_message(self) -> Any:
        """MISSION_CURRENT (to stream at 1 Hz): total excludes home, UINT16_MAX without a mission."""
        total = len(self._items) - 1 if self._items else NO_MISSION_TOTAL
        return self.mav.mission_current_encode(self._current_seq, total)

    # -- input ---------------------------------------------------------------------------------

    def _ack(self, partner: Partner, result: MissionResult, mission_type: int = _MISSION) -> Any:
        return self.mav.mission_ack_encode(partner[0], partner[1], int(result), mission_type)

    def _request(self, upload: _Upload) -> Any:
        encode = (self.mav.mission_request_int_encode if upload.flavour is Flavour.INT
                  else self.mav.mission_request_encode)
        return encode(upload.partner[0], upload.partner[1], len(upload.items), _MISSION)

    def _statustext(self, text: str) -> Any:
        return self.mav.statustext_encode(Severity.WARNING, statustext_bytes(text))

    def handle(self, msg: Any, now_s: float) -> list[Any]:
        """Process one received message at ``now_s`` (s); return the messages to send."""
        kind = msg.get_type()
        handler = self._HANDLERS.get(kind)
        if handler is None or not addressed_to(msg, self.system_id, self.component_id):
            return []
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", _MISSION)
        if mission_type == _MISSION:
            return handler(self, msg, partner, now_s)
        if kind == "MISSION_ACK":
            return []
        if mission_type in _EMPTY_TYPES:
            return self._on_empty_list(kind, msg, partner, mission_type)
        if mission_type == _ALL and kind == "MISSION_CLEAR_ALL":
            return self._clear(partner, _ALL)
        return [self._ack(partner, MissionResult.UNSUPPORTED, mission_type)]

    def _on_empty_list(self, kind: str, msg: Any, partner: Partner, mission_type: int) -> list[Any]:
        """Fence and rally: an empty list, answered without touching the mission or its transfers."""
        if kind == "MISSION_REQUEST_LIST":
            return [self.mav.mission_count_encode(partner[0], partner[1], 0, mission_type)]
        if kind in ("MISSION_ITEM", "MISSION_ITEM_INT"):
            return []  # no upload of this type is ever in progress
        if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
            result = MissionResult.INVALID_SEQUENCE  # every seq is beyond the empty list
        elif kind == "MISSION_CLEAR_ALL" or (kind == "MISSION_COUNT" and msg.count == 0):
            result = MissionResult.ACCEPTED  # the list is empty, as asked
        else:  # an upload of one or more items, partial lists
            result = MissionResult.UNSUPPORTED
        return [self._ack(partner, result, mission_type)]

    def tick(self, now_s: float) -> list[Any]:
        """Timeouts at ``now_s`` (s): re-request the expected item, or give up on the upload."""
        if self._download is not None and now_s >= self._download.deadline_s:
            self._download = None
        upload = self._upload
        if upload is None or now_s < upload.deadline_s:
            return []
        if upload.retries_left > 0:
            upload.retries_left -= 1
            upload.deadline_s = now_s + self.timeout_s
            if upload.alternate:
                upload.flavour = upload.flavour.other
            return [self._request(upload)]
        if not upload.items:  # nothing came back in any flavour: what we knew may be stale
            self._flavours.pop(upload.partner, None)
        return self._end_upload(upload, MissionResult.OPERATION_CANCELLED,
                                f"mission upload timeout at item {len(upload.items)}")

    # -- upload -------------------------------------------------------------------------------

    def _start_upload(self, partner: Partner, count: int, now_s: float) -> list[Any]:
        self._finished = None
        known = self._flavours.get(partner)
        upload = _Upload(partner=partner, count=count, flavour=known or Flavour.INT,
                         alternate=known is not Flavour.INT, deadline_s=now_s + self.timeout_s,
                         retries_left=self.retries)
        self._upload = upload
        return [self._request(upload)]

    def _end_upload(self, upload: _Upload, result: MissionResult, text: str = "") -> list[Any]:
        self._upload = None
        self._finished = _Finished(partner=upload.partner, count=upload.count, result=result)
        out = [self._ack(upload.partner, result)]
        if text:
            out.insert(0, self._statustext(text))
        return out

    def _install(self, items: tuple[MissionItem, ...]) -> tuple[MissionResult, str]:
        try:
            self._commit(items)
        except MissionItemError as exc:
            return exc.result, f"mission refused: {exc}"
        except ValueError as exc:
            return MissionResult.ERROR, f"mission refused: {exc}"
        self._items = items
        self._current_seq = self._first_seq()
        return MissionResult.ACCEPTED, ""

    def _on_count(self, msg: Any, partner: Partner, now_s: float) -> list[Any]:
        upload = self._upload
        if upload is not None and upload.partner != partner:
            return [self._ack(partner, MissionResult.DENIED)]
        if upload is not None and msg.count == upload.count and not upload.items:
            return self._on_stray(upload)  # a duplicated MISSION_COUNT
        if msg.count > self.max_items:
            self._upload = None
            return [self._ack(partner, MissionResult.NO_SPACE)]
        if msg.count == 0:
            self._upload = None
            result, text = self._install(())
            self._finished = _Finished(partner=partner, count=0, result=result)
            return ([self._statustext(text)] if text else []) + [self._ack(partner, result)]
        return self._start_upload(partner, msg.count, now_s)

    def _on_stray(self, upload: _Upload) -> list[Any]:
        expected = len(upload.items)
        if upload.rerequested == expected:
            return []
        upload.rerequested = expected
        return [self._request(upload)]

    def _on_item(self, msg: Any, partner: Partner, now_s: float) -> list[Any]:
        upload = self._upload
        if upload is None or upload.partner != partner:
            done = self._finished
            if (upload is None and done is not None and done.partner == partner
                    and msg.seq == done.count - 1):
                return [self._ack(partner, done.result)]  # our final ACK was lost: repeat it
            return []
        if msg.seq != len(upload.items):
            return self._on_stray(upload)
        try:
            item = MissionItem.from_message(msg)
        except MissionItemError as exc:
            return self._end_upload(upload, exc.result, f"mission refused: {exc}")
        if not upload.items:  # the first item fixes the flavour for the rest of the upload
            upload.flavour = Flavour.of(msg)
            upload.alternate = False
        upload.items.append(item)
        upload.deadline_s = now_s + self.timeout_s
        upload.retries_left = self.retries
        if len(upload.items) < upload.count:
            return [self._request(upload)]
        self._remember(partner, upload.flavour)
        result, text = self._install(tuple(upload.items))
        return self._end_upload(upload, result, text)

    # -- download, ack, clear, current ----------------------------------------------------------

    def _on_request_list(self, msg: Any, partner: Partner, now_s: float) -> list[Any]:
        self._download = _Download(partner=partner, items=self._items,
                                   deadline_s=now_s + self.timeout_s * (self.retries + 1))
        return [self.mav.mission_count_encode(partner[0], partner[1], len(self._items), _MISSION)]

    def _on_request(self, msg: Any, partner: Partner, now_s: float) -> list[Any]:
        self._remember(partner, Flavour.of(msg))
        download = self._download
        items = self._items
        if download is not None and now_s >= download.deadline_s:
            self._download = download = None  # expired (tick() may not have run since)
        if download is not None and download.partner == partner:
            items = download.items
            download.deadline_s = now_s + self.timeout_s * (self.retries + 1)
        if not 0 <= msg.seq < len(items):
            return [self._ack(partner, MissionResult.INVALID_SEQUENCE)]
        item = items[msg.seq]
        if msg.get_type() == "MISSION_REQUEST":
            return [item.to_legacy_message(self.mav, partner[0], partner[1])]
        return [item.to_message(self.mav, partner[0], partner[1])]

    def _on_ack(self, msg: Any, partner: Partner, now_s: float) -> list[Any]:
        if self._download is not None and self._download.partner == partner:
            self._download = None  # end of download
        upload = self._upload
        if upload is None or upload.partner != partner or msg.type == MissionResult.ACCEPTED:
            return []
        if msg.type != MissionResult.UNSUPPORTED:
            self._upload = None  # the ground station cancelled its upload
            return []
        # UNSUPPORTED refuses the flavour of a request (MAVSDK answers MISSION_REQUEST so): never a
        # cancel. Before the first item, switch to the other flavour once, for good, and ask again.
        if upload.items or upload.switched_on_nack:
            return []
        upload.switched_on_nack = True
        upload.flavour = upload.flavour.other
        upload.alternate = False
        upload.deadline_s = now_s + self.timeout_s
        return [self._request(upload)]

    def _on_clear(self, msg: Any, partner: Partner, now_s: float) -> list[Any]:
        return self._clear(partner, _MISSION)

    def _clear(self, partner: Partner, mission_type: int) -> list[Any]:
        """Clear the mission (MISSION_CLEAR_ALL of the mission or of ALL), answered in ``mission_type``."""
        if self._upload is not None and self._upload.partner != partner:
            return [self._ack(partner, MissionResult.DENIED, mission_type)]
        self._upload = None
        self._finished = None
        result, text = self._install(())
        return ([self._statustext(text)] if text else []) + [self._ack(partner, result, mission_type)]

    def _on_set_current(self, msg: Any, partner: Partner, now_s: float) -> list[Any]:
        if not self._valid_current(msg.seq):
            # The MISSION_CURRENT in force answers; the warning at most once a second, as a client
            # that retries on the unchanged answer could otherwise make a storm of it.
            out = [self.mission_current_message()]
            if now_s - self._refusal_text_s >= REFUSAL_TEXT_EVERY_S or now_s < self._refusal_text_s:
                self._refusal_text_s = now_s
                out.insert(0, self._statustext(f"mission: no item {msg.seq} to make current"))
            return out
        self._current_seq = msg.seq
        return [self.mission_current_message()]

    def _on_partial(self, msg: Any, partner: Partner, now_s: float) -> list[Any]:
        return [self._ack(partner, MissionResult.UNSUPPORTED)]

    _HANDLERS: ClassVar[dict[str, Callable[[MissionServer, Any, Partner, float], list[Any]]]] = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_ITEM": _on_item,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_REQUEST": _on_request,
        "MISSION_ACK": _on_ack,
        "MISSION_CLEAR_ALL": _on_clear,
        "MISSION_SET_CURRENT": _on_set_current,
        "MISSION_WRITE_PARTIAL_LIST": _on_partial,
        "MISSION_REQUEST_PARTIAL_LIST": _on_partial,
    }

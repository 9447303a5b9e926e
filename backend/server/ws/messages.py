"""Every message of the episode WebSocket, typed: the one schema the server and the browser share.

Route: ``/api/v1/participant/episodes/{episode_id}/stream``. Text messages are JSON objects with a ``type``
(:data:`ClientMessage` from the browser, :data:`ServerMessage` from the server); binary messages are video
frames from the server: a :data:`FRAME_HEADER` of 12 bytes, then one encoded image (PNG by default; the
``hello`` message names the MIME type). Nothing here can carry a condition's id, method or parameters.

``python -m backend.server.ws.messages`` rewrites the committed JSON Schema
(``backend/server/ws/stream.schema.json``) that the frontend's types are generated from; a test keeps it
current. Changing a message is a protocol change: bump :data:`PROTOCOL_VERSION`.
"""

from __future__ import annotations

import enum
import json
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Final, Literal

from pydantic import BaseModel, ConfigDict, Field, TypeAdapter

from backend.server.schemas import ClientEventKind, DetailKey, DetailValue

PROTOCOL_VERSION: Final = 2
SCHEMA_PATH = Path(__file__).resolve().parent / "stream.schema.json"

ActionName = Literal["lane_left", "idle", "lane_right", "faster", "slower"]
ACTION_NAMES: tuple[ActionName, ...] = ("lane_left", "idle", "lane_right", "faster", "slower")
"""Names of the env's meta-actions 0..4 (backend.envs.highway: LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER)."""

ACTION_LABELS: dict[ActionName, str] = {
    "lane_left": "Change to the left lane",
    "idle": "Keep lane and speed",
    "lane_right": "Change to the right lane",
    "faster": "Speed up",
    "slower": "Slow down",
}
"""What a participant reads for each action (plain language, no jargon)."""

Side = Literal["left", "right"]
QueryId = Annotated[str, Field(pattern=r"^q[0-9]{1,6}-[0-9]{1,3}$", description="Query id: q<step>-<sub>.")]
ClientTime = Annotated[float, Field(ge=0, le=1e14, strict=True, description="Client clock, Unix epoch [ms].")]
ClientKey = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")]


def query_id(step: int, sub: int) -> str:
    """The id of the query asked at decision ``step``, ``sub`` (stable across resumes of the episode)."""
    return f"q{step}-{sub}"


def parse_query_id(value: str) -> tuple[int, int]:
    """``(step, sub)`` of a query id that matched :data:`QueryId`."""
    step, sub = value[1:].split("-")
    return int(step), int(sub)


# ---- closing ----------------------------------------------------------------------------------------------


class CloseCode(enum.IntEnum):
    """Every code the server closes the stream with: WebSocket's own, and ``4000 + status`` for a refusal
    (:attr:`backend.server.errors.ServerError.close_code`)."""

    EPISODE_END = 1000
    SIMULATION_FAILED = 1011
    TRY_AGAIN = 1013
    BAD_REQUEST = 4400
    UNAUTHENTICATED = 4401
    NOT_FOUND = 4404
    AUTH_TIMEOUT = 4408
    CONFLICT = 4409
    PAYLOAD_TOO_LARGE = 4413
    INVALID_INPUT = 4422
    RATE_LIMITED = 4429
    SERVER_ERROR = 4500


class CloseReason(enum.StrEnum):
    """The reasons the browser tells closes apart by: a close reason is ``"<reason>: <detail>"``.

    A refusal's reason is its error code (any other one only says what its close code says); these are the
    ones the server names itself or that change what the browser does under the same code.
    """

    EPISODE_END = "episode_end"
    EPISODE_TAKEN_OVER = "episode_taken_over"
    EPISODE_BUSY = "episode_busy"
    MODEL_CHANGED = "model_changed"
    UNAVAILABLE = "unavailable"
    AUTH_TIMEOUT = "auth_timeout"
    SIMULATION_FAILED = "simulation_failed"


def close_reason(reason: CloseReason | str, detail: str = "") -> str:
    """The close reason text: the machine-readable reason, then what a person reads."""
    return f"{reason}: {detail}" if detail else str(reason)


# ---- client -> server -------------------------------------------------------------------------------------


class _ClientModel(BaseModel):
    model_config = ConfigDict(extra="forbid")


class AuthMessage(_ClientModel):
    """First message of every connection: the participant token (kept out of the URL and the access logs)."""

    type: Literal["auth"]
    token: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,200}$", description="URL-safe base64, as issued.")]
    protocol_version: Literal[2] = Field(PROTOCOL_VERSION, description="The message schema the client speaks.")


class StartMessage(_ClientModel):
    """The countdown is over (or the participant resumed): start or continue the drive."""

    type: Literal["start"]


class AnswerMessage(_ClientModel):
    """The participant's choice in the open query; resending it (same query, same side) is harmless."""

    type: Literal["answer"]
    query_id: QueryId
    side: Side = Field(description="The option picked, by where it was on screen.")
    shown_at_ms: ClientTime = Field(description="When both options (with their previews) were first displayed.")
    answered_at_ms: ClientTime = Field(description="When the participant picked; response time = answered - shown.")
    answer_id: ClientKey | None = Field(None, description="Client's idempotency key (default: the query id).")


class EventMessage(_ClientModel):
    """A client event during the drive (focus, blur, visibility, resize, ...); stored once per event_id."""

    type: Literal["event"]
    event_id: ClientKey
    kind: ClientEventKind
    client_time_ms: ClientTime | None = None
    detail: dict[DetailKey, DetailValue] | None = Field(None, max_length=20)


ClientMessage = Annotated[AuthMessage | StartMessage | AnswerMessage | EventMessage, Field(discriminator="type")]
CLIENT_MESSAGE = TypeAdapter(ClientMessage)


# ---- server -> client -------------------------------------------------------------------------------------


class FrameFormat(BaseModel):
    mime_type: str = Field(description="Type of the image after each binary frame header, e.g. image/png.")
    width: int = Field(description="[px]")
    height: int = Field(description="[px]")
    rate_hz: float = Field(description="Live frames per second of real time (the simulation frequency).")
    per_step: int = Field(description="Frames per decision step (one simulated second).")


class HelloMessage(BaseModel):
    """Sent once the token is accepted: what the drive is, and where it continues from."""

    type: Literal["hello"] = "hello"
    protocol_version: int = PROTOCOL_VERSION
    episode_id: str
    page_id: str
    block_label: str | None = Field(description="The car's name, e.g. 'Car B'; empty for the practice drive.")
    is_practice: bool
    duration_s: float = Field(description="Length of the drive [s] (simulated).")
    countdown_s: float = Field(description="Countdown to show before sending 'start' [s].")
    decision_interval_s: float = Field(description="Simulated time between two decisions [s].")
    frame: FrameFormat
    resumed: bool = Field(description="The drive continues where a previous connection left it.")
    step: int = Field(description="Decision step the drive continues from (0 at the start).")
    t_s: float = Field(description="Simulated time the drive continues from [s].")
    query_timeout_s: float | None = Field(description="How long a question waits for an answer [s]; none: no limit.")
    speed_m_s: float = Field(description="The car's speed where the drive continues from [m/s].")
    lane: int = Field(description="The car's lane where the drive continues from (0 = leftmost).")


class ActionMessage(BaseModel):
    """The car acts: the live frames of ``step`` follow (one simulated second)."""

    type: Literal["action"] = "action"
    step: int
    t_s: float = Field(description="Simulated time of the decision [s].")
    action: ActionName
    label: str
    speed_m_s: float = Field(description="The car's speed at the decision, before the step's frames [m/s].")
    lane: int = Field(description="The car's lane at the decision (0 = leftmost).")


class OptionOutcome(BaseModel):
    """Where the option's preview clip (one simulated second from the question's state) leaves the car."""

    lane: int = Field(description="The car's lane at the clip's last frame (0 = leftmost).")
    speed_m_s: float = Field(description="The car's speed at the clip's last frame [m/s].")
    crashed: bool = Field(description="The car crashed during the clip.")


class QueryOption(BaseModel):
    side: Side
    action: ActionName
    label: str
    preview_frames: int = Field(description="Binary preview frames that follow for this side.")
    outcome: OptionOutcome


class QueryMessage(BaseModel):
    """The car asks: the drive is paused until the answer; both options' preview clips follow as binary frames."""

    type: Literal["query"] = "query"
    query_id: str
    step: int
    t_s: float = Field(description="Simulated time of the question [s].")
    left: QueryOption
    right: QueryOption
    timeout_s: float | None = Field(description="Seconds until the car decides by itself; none: it waits.")


class AnswerAckMessage(BaseModel):
    """The answer is stored (committed before this is sent)."""

    type: Literal["answer_ack"] = "answer_ack"
    query_id: str
    side: Side
    duplicate: bool = Field(description="This answer had been stored already (a resend); nothing changed.")


class QueryTimeoutMessage(BaseModel):
    """Nobody answered in time; the question is closed."""

    type: Literal["query_timeout"] = "query_timeout"
    query_id: str


class EpisodeSummary(BaseModel):
    simulated_s: float = Field(description="Simulated time driven [s].")
    questions: int = Field(description="Questions the car asked.")
    answered: int = Field(description="Questions answered.")


class EpisodeEndMessage(BaseModel):
    """The drive is over; the server closes the socket (1000) after this."""

    type: Literal["episode_end"] = "episode_end"
    reason: Literal["time_up", "crashed", "query_timeout"]
    status: Literal["completed", "abandoned"]
    summary: EpisodeSummary
    next_page_id: str = Field(description="The participant's current page after the drive.")


class ErrorMessage(BaseModel):
    """A refused client message that does not end the connection (e.g. an answer to a closed question)."""

    type: Literal["error"] = "error"
    status: int = Field(description="The HTTP status the problem maps to (409, 422, ...).")
    error: str = Field(description="Stable name of the problem.")
    detail: str


ServerMessage = Annotated[
    HelloMessage
    | ActionMessage
    | QueryMessage
    | AnswerAckMessage
    | QueryTimeoutMessage
    | EpisodeEndMessage
    | ErrorMessage,
    Field(discriminator="type"),
]


# ---- binary frames ----------------------------------------------------------------------------------------


class FrameKind(enum.IntEnum):
    """What a binary frame shows."""

    LIVE = 0
    """Frame ``index`` (0..per_step-1) of decision step ``step``: the state after sub-step index + 1."""
    PREVIEW_LEFT = 1
    """Frame ``index`` of the preview clip of the left option of query q<step>-<sub>."""
    PREVIEW_RIGHT = 2
    """Frame ``index`` of the preview clip of the right option of query q<step>-<sub>."""
    STILL = 3
    """The current state, sent after ``hello`` (behind the countdown, or where a resumed drive stands)."""


FRAME_HEADER = struct.Struct(">BBHIHH")
"""Big-endian: version (u8, = PROTOCOL_VERSION), kind (u8, FrameKind), index (u16), step (u32), sub (u16, the
query's sub-index for previews, else 0), reserved (u16, 0). 12 bytes; the image follows."""


@dataclass(frozen=True)
class FrameHeader:
    kind: FrameKind
    index: int
    step: int
    sub: int = 0

    def pack(self, image: bytes) -> bytes:
        """The binary message: header, then the image."""
        return FRAME_HEADER.pack(PROTOCOL_VERSION, int(self.kind), self.index, self.step, self.sub, 0) + image

    @classmethod
    def unpack(cls, message: bytes) -> tuple[FrameHeader, bytes]:
        """Header and image of a binary message (the browser does the same with a DataView)."""
        version, kind, index, step, sub, _ = FRAME_HEADER.unpack_from(message)
        if version != PROTOCOL_VERSION:
            raise ValueError(f"frame of protocol version {version}, expected {PROTOCOL_VERSION}")
        return cls(FrameKind(kind), index, step, sub), message[FRAME_HEADER.size :]


# ---- JSON Schema ------------------------------------------------------------------------------------------


class StreamMessages(BaseModel):
    """Both directions of the episode WebSocket (the container only gathers the two unions in one schema)."""

    client: ClientMessage
    server: ServerMessage


def stream_json_schema() -> dict:
    """The JSON Schema of every text message, with the binary frame layout in its description."""
    schema = StreamMessages.model_json_schema()
    schema["title"] = "Interject episode stream"
    schema["description"] = (
        f"Messages of /api/v1/participant/episodes/{{episode_id}}/stream, protocol version {PROTOCOL_VERSION}. "
        "Text messages are JSON: 'client' lists what the browser sends, 'server' what it receives. Binary "
        "messages (server to browser) are frames: a 12-byte big-endian header - version u8, kind u8 "
        "(0 live, 1 preview left, 2 preview right, 3 still), index u16, step u32, sub u16, reserved u16 - "
        "then one image of the type named in hello.frame.mime_type."
    )
    schema["x-frame-kinds"] = {kind.name.lower(): int(kind) for kind in FrameKind}
    for closing in (CloseCode, CloseReason):
        schema["$defs"][closing.__name__] = TypeAdapter(closing).json_schema()
    return schema


def stream_json_schema_text() -> str:
    return json.dumps(stream_json_schema(), indent=2, sort_keys=True) + "\n"


if __name__ == "__main__":
    SCHEMA_PATH.write_text(stream_json_schema_text(), encoding="utf-8")
    print(f"wrote {SCHEMA_PATH}")

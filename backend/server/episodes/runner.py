"""One episode over one WebSocket: the loop that joins the worker, the database and the browser.

Per decision step the runner stores the decision, asks the worker to execute it, and streams the step's 15
frames at 15 Hz of real time, while the worker already computes the next decision (so physics never runs on
the event loop and the stream has a second of slack). A query pauses the stream: the query and both preview
clips go out, the answer is committed to the database, then acknowledged, then the worker learns from it and
decides again at the same state. Three tasks run per connection: the drive, the reader of client messages,
and the lease keeper; whichever ends first ends the others.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable

from fastapi import WebSocket
from pydantic import BaseModel, ValidationError
from starlette.websockets import WebSocketDisconnect, WebSocketState

from backend.server.db.base import utcnow
from backend.server.db.models import EpisodeStatus
from backend.server.episodes import store
from backend.server.episodes.lease import LeaseLostError
from backend.server.episodes.service import EpisodeService
from backend.server.episodes.spec import STEP_FRAMES, DecisionOut, ResumeOut, StepOut
from backend.server.episodes.store import EpisodeAccess
from backend.server.episodes.workers import SimHandle
from backend.server.errors import (
    BadRequestError,
    ConflictError,
    InvalidInputError,
    PayloadTooLargeError,
    RateLimitedError,
    ServerError,
)
from backend.server.settings import Settings
from backend.server.state import ServerState
from backend.server.ws.messages import (
    ACTION_LABELS,
    ACTION_NAMES,
    CLIENT_MESSAGE,
    ActionMessage,
    AnswerAckMessage,
    AnswerMessage,
    AuthMessage,
    ClientMessage,
    CloseCode,
    CloseReason,
    EpisodeEndMessage,
    EpisodeSummary,
    ErrorMessage,
    EventMessage,
    FrameFormat,
    FrameHeader,
    FrameKind,
    HelloMessage,
    OptionOutcome,
    QueryMessage,
    QueryOption,
    QueryTimeoutMessage,
    StartMessage,
    close_reason,
    parse_query_id,
    query_id,
)

FRAME_RATE_HZ = 15.0


class Connection:
    """The socket with one lock for sends (the drive and the reader both send) and the size-checked reader."""

    def __init__(self, websocket: WebSocket, max_message_bytes: int) -> None:
        self.websocket = websocket
        self.max_message_bytes = max_message_bytes
        self._send_lock = asyncio.Lock()
        self.tap: Callable[[str | bytes, bool], None] | None = None
        """Sees every message once it is sent (the watchers' fan-out); must never block."""

    async def send(self, message: BaseModel) -> None:
        text = message.model_dump_json()
        async with self._send_lock:
            await self.websocket.send_text(text)
            if self.tap is not None:
                self.tap(text, isinstance(message, HelloMessage))

    async def send_frame(self, header: FrameHeader, image: bytes) -> None:
        packed = header.pack(image)
        async with self._send_lock:
            await self.websocket.send_bytes(packed)
            if self.tap is not None:
                self.tap(packed, False)

    async def receive(self) -> ClientMessage:
        """The next client message; bad input raises the server error its close code comes from."""
        message = await self.websocket.receive()
        if message["type"] == "websocket.disconnect":
            raise WebSocketDisconnect(message.get("code", 1000))
        text = message.get("text")
        if text is None:
            raise BadRequestError("binary messages are not accepted; send JSON text", code="binary_message")
        if len(text.encode()) > self.max_message_bytes:
            raise PayloadTooLargeError(f"message above {self.max_message_bytes} bytes", code="message_too_large")
        try:
            return CLIENT_MESSAGE.validate_json(text)
        except ValidationError as exc:
            if any(error["type"] == "json_invalid" for error in exc.errors()):
                raise BadRequestError("the message is not valid JSON", code="malformed_message") from exc
            first = exc.errors()[0]
            where = ".".join(str(part) for part in first["loc"])
            raise InvalidInputError(f"invalid message: {where}: {first['msg']}", code="invalid_message") from exc

    async def close(self, code: CloseCode, reason: str) -> None:
        """Close with ``code`` and a reason text from :func:`~backend.server.ws.messages.close_reason`."""
        if self.websocket.client_state is WebSocketState.CONNECTED:
            with contextlib.suppress(RuntimeError, OSError):
                await self.websocket.close(code, reason.encode()[:120].decode(errors="ignore"))


def stream_frame_rate_hz(settings: Settings, access: EpisodeAccess) -> float:
    """Frames per second of wall time for ``access``'s drive: the simulation's 15 Hz for people, sped up by
    ``synthetic_stream_speed`` only for simulated participants."""
    return FRAME_RATE_HZ * (settings.synthetic_stream_speed if access.is_synthetic else 1.0)


class EpisodeRunner:
    """Runs (or resumes) one episode for one authenticated connection."""

    def __init__(self, conn: Connection, state: ServerState, service: EpisodeService, access: EpisodeAccess) -> None:
        self.conn = conn
        self.state = state
        self.service = service
        self.access = access
        self.settings = state.settings
        self.frame_rate_hz = stream_frame_rate_hz(self.settings, access)
        """Frames per second of wall time: the simulation's 15 Hz, sped up only for simulated participants."""
        self.db = state.db
        self.started = asyncio.Event()
        self.done = asyncio.Event()
        self._query: DecisionOut | None = None
        self._answer: asyncio.Future[int] | None = None
        self._query_lock = asyncio.Lock()
        self._tasks: list[asyncio.Task] = []
        self._ending = False
        hubs, row_id = service.watchers, access.episode_id
        conn.tap = lambda message, is_hello: hubs.publish(row_id, message, is_hello)

    # -- life cycle -----------------------------------------------------------------------------------------

    async def run(self) -> None:
        """Take the episode over from any other connection of this process, claim its lease, drive it."""
        episode_id = self.access.episode_id
        await self.service.take_over(episode_id, self)
        handle: SimHandle | None = None
        try:
            pool, model_sha256, task_prior = self.service.started()
            spec, history, attempts = await asyncio.to_thread(
                store.claim,
                self.db,
                self.state.protocols,
                episode_id,
                self.service.owner,
                self.settings.episode_lease_s,
                model_sha256,
                self.settings.fast_road,
                task_prior=task_prior,
            )
            try:
                handle, resume = await pool.open(spec, history)
                await asyncio.to_thread(
                    store.store_frames, self.db, episode_id, self.service.owner, resume.rows, resume.features
                )
                await self._hello(resume, resumed=bool(history) or attempts > 1)
                self._tasks = [
                    asyncio.create_task(self._drive(handle, resume)),
                    asyncio.create_task(self._read()),
                    asyncio.create_task(self._keep_lease()),
                ]
                finished, _ = await asyncio.wait(self._tasks, return_when=asyncio.FIRST_COMPLETED)
                for task in self._tasks:
                    task.cancel()
                await asyncio.gather(*self._tasks, return_exceptions=True)
                for task in finished:
                    error = None if task.cancelled() else task.exception()
                    if error is not None:
                        raise error
            finally:
                if handle is not None:
                    await handle.close()
                await asyncio.to_thread(store.release, self.db, episode_id, self.service.owner)
        finally:
            self.service.watchers.runner_left(episode_id, ended=self._ending)
            self.service.release(episode_id, self)
            self.done.set()

    async def stop(self, code: CloseCode, reason: str) -> None:
        """End this connection (another one takes the episode over) and wait until its lease is released."""
        await self.conn.close(code, reason)
        for task in self._tasks:
            task.cancel()
        await self.done.wait()

    async def _hello(self, resume: ResumeOut, resumed: bool) -> None:
        access = self.access
        width, height = resume.frame_size
        await self.conn.send(
            HelloMessage(
                episode_id=access.public_id,
                page_id=access.page_id,
                block_label=access.block_label,
                is_practice=access.is_practice,
                duration_s=access.duration_s,
                countdown_s=access.countdown_s,
                decision_interval_s=1.0,
                frame=FrameFormat(
                    mime_type="image/png", width=width, height=height, rate_hz=FRAME_RATE_HZ, per_step=STEP_FRAMES
                ),
                resumed=resumed,
                step=resume.step,
                t_s=resume.t_s,
                query_timeout_s=access.protocol.query_timeout.timeout_s,
                speed_m_s=resume.ego.speed_m_s,
                lane=resume.ego.lane,
            )
        )
        if resume.still is not None:
            await self.conn.send_frame(FrameHeader(FrameKind.STILL, 0, resume.step), resume.still)

    async def _keep_lease(self) -> None:
        interval = self.settings.episode_lease_s / 3
        while True:
            await asyncio.sleep(interval)
            lease_s = self.settings.episode_lease_s
            held = await asyncio.to_thread(store.renew, self.db, self.access.episode_id, self.service.owner, lease_s)
            if not held and not self._ending:  # finishing the episode clears the lease itself
                raise ConflictError("another connection runs this drive now", code=CloseReason.EPISODE_BUSY)

    # -- the drive ------------------------------------------------------------------------------------------

    async def _drive(self, handle: SimHandle, resume: ResumeOut) -> None:
        if resume.ended is not None:
            await self._end(resume.ended, resume.t_s)
            return
        await self.started.wait()
        loop = asyncio.get_running_loop()
        episode_id = self.access.episode_id
        pending = await handle.decide()
        playback: asyncio.Task | None = None
        next_frame_at = loop.time()
        while True:
            decision = pending
            decision_id = await asyncio.to_thread(
                store.store_decision, self.db, episode_id, self.service.owner, decision, utcnow()
            )
            if decision.kind == "query":
                if playback is not None:
                    await playback
                chosen = await self._ask(handle, decision, decision_id)
                if chosen is None:
                    return  # abandoned on timeout
                if isinstance(chosen, DecisionOut):
                    pending = chosen  # timed out: the car acts on its belief
                    continue
                await handle.answer(chosen)
                pending = await handle.decide()
                continue
            step = asyncio.create_task(handle.execute(decision.action))
            try:
                if playback is not None:
                    await playback
                out = await step
            except BaseException:
                step.cancel()
                raise
            next_frame_at = max(next_frame_at, loop.time())
            playback = asyncio.create_task(self._play(decision, out, next_frame_at))
            next_frame_at += len(out.frames) / self.frame_rate_hz
            await asyncio.to_thread(
                store.store_frames, self.db, episode_id, self.service.owner, out.rows, [out.features]
            )
            if out.ended is not None:
                await playback
                await self._end(out.ended, out.rows[-1].t_s if out.rows else decision.t_s)
                return
            pending = await handle.decide()

    async def _play(self, decision: DecisionOut, out: StepOut, start: float) -> None:
        """The step's action notice, then its frames at 15 Hz from ``start`` (event-loop clock)."""
        loop = asyncio.get_running_loop()
        action = ACTION_NAMES[out.action]
        await self.conn.send(
            ActionMessage(
                step=out.step,
                t_s=decision.t_s,
                action=action,
                label=ACTION_LABELS[action],
                speed_m_s=decision.ego.speed_m_s,
                lane=decision.ego.lane,
            )
        )
        for index, image in enumerate(out.frames):
            delay = start + index / self.frame_rate_hz - loop.time()
            if delay > 0:
                await asyncio.sleep(delay)
            await self.conn.send_frame(FrameHeader(FrameKind.LIVE, index, out.step), image)

    async def _ask(self, handle: SimHandle, decision: DecisionOut, decision_id: int) -> int | DecisionOut | None:
        """Show the query and wait: the chosen action, the forced decision after a timeout, or None (abandoned)."""
        episode_id = self.access.episode_id
        owner = self.service.owner
        await asyncio.to_thread(store.open_query, self.db, episode_id, owner, decision_id, decision, utcnow())
        if decision.left_action is None or decision.right_action is None:
            raise RuntimeError("a query decision comes with its two options")
        sides = {"left": decision.left_action, "right": decision.right_action}
        options = {
            side: QueryOption(
                side=side,
                action=ACTION_NAMES[action],
                label=ACTION_LABELS[ACTION_NAMES[action]],
                preview_frames=len(decision.previews.get(action, [])),
                outcome=OptionOutcome(
                    lane=decision.outcomes[action].lane,
                    speed_m_s=decision.outcomes[action].speed_m_s,
                    crashed=decision.outcomes[action].crashed,
                ),
            )
            for side, action in sides.items()
        }
        timeout_s = self.access.protocol.query_timeout.timeout_s
        qid = query_id(decision.step, decision.sub)
        self._answer = asyncio.get_running_loop().create_future()
        self._query = decision
        await self.conn.send(
            QueryMessage(
                query_id=qid,
                step=decision.step,
                t_s=decision.t_s,
                left=options["left"],
                right=options["right"],
                timeout_s=timeout_s,
            )
        )
        for kind, side in ((FrameKind.PREVIEW_LEFT, "left"), (FrameKind.PREVIEW_RIGHT, "right")):
            for index, image in enumerate(decision.previews.get(sides[side], [])):
                await self.conn.send_frame(FrameHeader(kind, index, decision.step, decision.sub), image)
        try:
            return await asyncio.wait_for(asyncio.shield(self._answer), timeout_s)
        except TimeoutError:
            async with self._query_lock:
                if self._answer.done():  # answered while the timer ran out
                    return self._answer.result()
                self._query = None
                abandon = self.access.protocol.query_timeout.on_timeout == "abandon_episode"
                forced = None if abandon else await handle.timeout()
                await asyncio.to_thread(
                    store.time_out_query, self.db, episode_id, owner, decision.step, decision.sub, forced, utcnow()
                )
            await self.conn.send(QueryTimeoutMessage(query_id=qid))
            if abandon:
                await self._end("query_timeout", decision.t_s, EpisodeStatus.ABANDONED)
                return None
            return forced
        finally:
            self._query = None

    async def _end(self, reason: str, t_s: float, status: EpisodeStatus = EpisodeStatus.COMPLETED) -> None:
        episode_id = self.access.episode_id
        self._ending = True
        next_page = await asyncio.to_thread(
            store.finish, self.db, self.state.protocols, episode_id, self.service.owner, status, utcnow()
        )
        asked, answered = await asyncio.to_thread(store.counts, self.db, episode_id)
        await self.conn.send(
            EpisodeEndMessage(
                reason=reason,
                status=status.value,
                summary=EpisodeSummary(simulated_s=t_s, questions=asked, answered=answered),
                next_page_id=next_page,
            )
        )
        await self.conn.close(CloseCode.EPISODE_END, close_reason(CloseReason.EPISODE_END))

    # -- client messages ------------------------------------------------------------------------------------

    async def _read(self) -> None:
        while True:
            message = await self.conn.receive()
            if isinstance(message, StartMessage):
                self.started.set()
            elif isinstance(message, AnswerMessage):
                await self._on_answer(message)
            elif isinstance(message, EventMessage):
                await self._on_event(message)
            elif isinstance(message, AuthMessage):
                error = ConflictError("this connection is authenticated already", code="already_authenticated")
                await self._refuse(error)

    async def _on_event(self, message: EventMessage) -> None:
        try:
            await asyncio.to_thread(
                store.record_event,
                self.db,
                self.access,
                message,
                utcnow(),
                self.state.limits,
                self.settings.max_events_per_participant,
            )
        except RateLimitedError as exc:  # refused and not stored; the drive goes on
            await self._refuse(exc)

    async def _on_answer(self, message: AnswerMessage) -> None:
        if message.answered_at_ms < message.shown_at_ms:
            await self._refuse(InvalidInputError("answered_at_ms is before shown_at_ms", code="invalid_message"))
            return
        step, sub = parse_query_id(message.query_id)
        async with self._query_lock:
            current, waiting = self._query, self._answer
            is_open = (
                current is not None
                and (current.step, current.sub) == (step, sub)
                and waiting is not None
                and not waiting.done()
            )
            try:
                chosen, duplicate = await asyncio.to_thread(
                    store.commit_answer,
                    self.db,
                    self.access.episode_id,
                    self.service.owner,
                    step,
                    sub,
                    message.side,
                    message.answered_at_ms - message.shown_at_ms,
                    message.answer_id or message.query_id,
                    current.belief_after if is_open and current is not None else None,
                    utcnow(),
                )
            except LeaseLostError:
                raise  # not ours any more: close, and the browser reconnects to whoever runs it now
            except ConflictError as exc:
                await self._refuse(exc)
                return
            await self.conn.send(AnswerAckMessage(query_id=message.query_id, side=message.side, duplicate=duplicate))
            if is_open and waiting is not None and not duplicate:
                waiting.set_result(chosen)

    async def _refuse(self, error: ServerError) -> None:
        await self.conn.send(ErrorMessage(status=error.status_code, error=error.code, detail=error.detail))

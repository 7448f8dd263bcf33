"""Sessions: one robot run each, its Mapper, its sequence numbers, checkpoints and watchers;
and the registry of a mapper server's sessions (create, get, list, close, restore).

A session integrates its frames one at a time in sequence-number order: a frame whose number
is not above the last integrated one is acknowledged as a duplicate and not integrated again,
so a robot that resends after a reconnect (or after a mapper restart, from the number GetSession
reports) never integrates a frame twice. A bad frame is rejected in its acknowledgement and
changes nothing. No gRPC here: the servicer translates.
"""

from __future__ import annotations

import enum
import logging
import re
import threading
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fruitmap.errors import (
    AlreadyExistsError,
    FailedPreconditionError,
    FruitmapError,
    InvalidArgumentError,
    NotFoundError,
    ResourceExhaustedError,
)
from fruitmap.mapper import persistence
from fruitmap.mapper.frame import MapperFrame
from fruitmap.mapper.map.fruit_submap import FruitStatus, FruitSubmap
from fruitmap.mapper.mapper import FrameReport, Mapper
from fruitmap.mapper.settings import MapSettings, map_settings
from fruitmap.mapper.watch import WatchHub

_log = logging.getLogger(__name__)

SESSION_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$")


class SessionState(enum.Enum):
    OPEN = "open"
    CLOSING = "closing"
    CLOSED = "closed"


@dataclass
class FrameAck:
    index: int
    status: str  # "integrated", "rejected" or "duplicate"
    message: str = ""
    reason: str = ""
    report: FrameReport | None = None


@dataclass
class SessionInfo:
    """What a session was created with."""

    session_id: str
    robot_id: str = ""
    K: np.ndarray | None = None
    size: tuple[int, int] | None = None  # (height, width)
    depth_scale: float = 1000.0
    created_unix_s: float = field(default_factory=time.time)

    def to_meta(self) -> dict:
        return {
            "session_id": self.session_id,
            "robot_id": self.robot_id,
            "K": None if self.K is None else np.asarray(self.K).tolist(),
            "size": None if self.size is None else list(self.size),
            "depth_scale": self.depth_scale,
            "created_unix_s": self.created_unix_s,
        }

    @classmethod
    def from_meta(cls, meta: dict) -> SessionInfo:
        return cls(
            meta["session_id"],
            meta["robot_id"],
            None if meta["K"] is None else np.asarray(meta["K"], dtype=np.float64),
            None if meta["size"] is None else tuple(meta["size"]),
            meta["depth_scale"],
            meta["created_unix_s"],
        )


class Session:
    def __init__(
        self,
        info: SessionInfo,
        mapper: Mapper,
        *,
        folder: Path | None,
        checkpoint_every_frames: int,
    ):
        self.info = info
        self.mapper = mapper
        self.state = SessionState.OPEN
        self.frames_rejected = 0
        self.checkpoint_unix_s = 0.0
        self.watchers = WatchHub()
        self._folder = folder
        self._checkpoint_every = checkpoint_every_frames
        self._since_checkpoint = 0
        self._lock = threading.RLock()  # one frame at a time
        self._writer: threading.Thread | None = None
        mapper.add_listener(self._on_fruit)

    @property
    def session_id(self) -> str:
        return self.info.session_id

    # -- frames -------------------------------------------------------------------------------

    def decode(self, message):
        """The MapperFrame of a Frame message, or the FrameAck that rejects it (no state is
        read or changed: frames can be decoded ahead while the previous one integrates)."""
        from fruitmap.mapper.frame_codec import frame_from_proto

        try:
            return frame_from_proto(
                message, K=self.info.K, size=self.info.size, depth_scale=self.info.depth_scale
            )
        except InvalidArgumentError as error:
            return FrameAck(int(message.index), "rejected", error.message, error.reason)

    def integrate(self, frame) -> FrameAck:
        """Integrates a decoded frame (or a Frame message), or says why not."""
        if not isinstance(frame, MapperFrame | FrameAck):
            frame = self.decode(frame)
        with self._lock:
            if self.state is not SessionState.OPEN:
                raise FailedPreconditionError(
                    f"session {self.session_id} is {self.state.value}: it takes no frames",
                    reason="SESSION_CLOSED",
                )
            index = frame.index
            last = self.mapper.last_frame_index
            if last is not None and index <= last:
                what = "duplicate" if index == last else "out of order"
                return FrameAck(
                    index,
                    "duplicate",
                    f"frame {index} is {what}: frames up to {last} are integrated",
                    "DUPLICATE_FRAME",
                )
            if isinstance(frame, FrameAck):  # rejected by its decoding
                self.frames_rejected += 1
                return frame
            try:
                report = self.mapper.integrate(frame)
            except InvalidArgumentError as error:
                self.frames_rejected += 1
                return FrameAck(index, "rejected", error.message, error.reason)
            self._since_checkpoint += 1
            if self._folder is not None and self._since_checkpoint >= self._checkpoint_every:
                self.checkpoint()
            return FrameAck(index, "integrated", report=report)

    # -- lifecycle ----------------------------------------------------------------------------

    def close(self, *, wait: bool, timeout_s: float | None) -> bool:
        """Freezes every fruit (CLOSING); CLOSED once every completion is done. With `wait`,
        returns once it is (False if `timeout_s` passed first)."""
        with self._lock:
            if self.state is SessionState.OPEN:
                self.state = SessionState.CLOSING
                self.mapper.close(wait=False)
        if wait:
            self.mapper.close(wait=True, timeout_s=timeout_s)
        self._close_if_done()
        if self.state is not SessionState.CLOSED:
            self.checkpoint()
        return self.state is SessionState.CLOSED

    def _close_if_done(self) -> None:
        with self._lock:
            # Without a completer, frozen fruits stay frozen: nothing to wait for.
            idle = self.counts()["pending"] == 0 or not self.mapper.has_completer
            if self.state is SessionState.CLOSING and idle:
                self.state = SessionState.CLOSED
                self.checkpoint()
                self.watchers.end()

    def checkpoint(self, *, wait: bool = False) -> None:
        """Writes the session's checkpoint (the snapshot under the lock, the file on a thread)."""
        if self._folder is None:
            return
        with self._lock:
            if self._writer is not None:
                self._writer.join()  # one write at a time, in order
            with self.mapper.locked():
                arrays = persistence.snapshot(self.mapper, self._meta())
            self._since_checkpoint = 0
            self._writer = threading.Thread(
                target=self._write, args=(arrays,), name=f"checkpoint-{self.session_id}"
            )
            self._writer.start()
        if wait:
            self._writer.join()

    def _write(self, arrays) -> None:
        try:
            persistence.write_atomically(self._folder, arrays)
            self.checkpoint_unix_s = time.time()
        except OSError:
            _log.exception("session %s: checkpoint failed", self.session_id)

    def flush(self) -> None:
        """Waits for a checkpoint being written."""
        writer = self._writer
        if writer is not None:
            writer.join()

    def _meta(self) -> dict:
        return {
            "info": self.info.to_meta(),
            "state": self.state.value,
            "frames_rejected": self.frames_rejected,
        }

    def _on_fruit(self, submap: FruitSubmap) -> None:
        if submap.status.is_done:
            self.watchers.publish(submap.fruit_id)
            if self.state is SessionState.CLOSING:
                self._close_if_done()

    # -- queries ------------------------------------------------------------------------------

    def counts(self) -> dict[str, int]:
        fruits = self.mapper.fruits()
        done = sum(s.status in (FruitStatus.COMPLETED, FruitStatus.IMPLAUSIBLE) for s in fruits)
        return {
            "total": len(fruits),
            "completed": done,
            "failed": sum(s.status is FruitStatus.FAILED for s in fruits),
            "tracking": sum(s.status is FruitStatus.TRACKING for s in fruits),
            "pending": sum(
                s.status in (FruitStatus.FROZEN, FruitStatus.COMPLETING) for s in fruits
            ),
        }


@dataclass
class RegistrySettings:
    data_dir: Path | None = None
    checkpoint_every_frames: int = 50
    max_sessions: int = 64
    completion_workers: int = 2


class SessionRegistry:
    """The sessions of one mapper server; the only owner of their Mappers."""

    def __init__(self, settings: RegistrySettings, completer=None, species=None):
        """`species`: the SpeciesTable every session's Mapper uses (default: the shipped
        species; fruitmap.mapper.species_table)."""
        self.settings = settings
        self._completer = completer
        self._species = species
        self._sessions: dict[str, Session] = {}
        self._lock = threading.Lock()

    def _mapper(self, settings: MapSettings) -> Mapper:
        return Mapper(
            settings,
            completer=self._completer,
            completion_workers=self.settings.completion_workers,
            species=self._species,
        )

    def _folder(self, session_id: str) -> Path | None:
        return None if self.settings.data_dir is None else self.settings.data_dir / session_id

    def create(self, info: SessionInfo, map_params: dict[str, str]) -> Session:
        if not info.session_id:
            info.session_id = uuid.uuid4().hex[:16]
        if not SESSION_ID.match(info.session_id):
            raise InvalidArgumentError(
                f"session_id {info.session_id[:80]!r}: 1-64 letters, digits, '.', '_' or '-'",
                reason="BAD_SESSION_ID",
            )
        if not (np.isfinite(info.depth_scale) and info.depth_scale > 0):
            raise InvalidArgumentError(
                f"depth_scale must be positive (units per metre), got {info.depth_scale}",
                reason="BAD_DEPTH_SCALE",
            )
        settings = map_settings(**map_params)
        with self._lock:
            if info.session_id in self._sessions:
                raise AlreadyExistsError(
                    f"session {info.session_id} exists", reason="SESSION_EXISTS"
                )
            if len(self._sessions) >= self.settings.max_sessions:
                raise ResourceExhaustedError(
                    f"{len(self._sessions)} sessions are open, the most this mapper keeps; close "
                    "one first",
                    reason="TOO_MANY_SESSIONS",
                )
            session = Session(
                info,
                self._mapper(settings),
                folder=self._folder(info.session_id),
                checkpoint_every_frames=self.settings.checkpoint_every_frames,
            )
            self._sessions[info.session_id] = session
        session.checkpoint()
        return session

    def get(self, session_id: str) -> Session:
        with self._lock:
            session = self._sessions.get(session_id)
        if session is None:
            raise NotFoundError(
                f"no session {session_id[:80]!r}", reason="UNKNOWN_SESSION",
                metadata={"session_id": session_id[:80]},
            )  # fmt: skip
        return session

    def list(self) -> list[Session]:
        with self._lock:
            return sorted(self._sessions.values(), key=lambda s: s.session_id)

    def restore(self) -> int:
        """Re-opens every session checkpointed under the data directory; returns how many.
        Fruits that were frozen or being completed are queued again."""
        if self.settings.data_dir is None or not self.settings.data_dir.is_dir():
            return 0
        restored = 0
        for path in sorted(self.settings.data_dir.glob(f"*/{persistence.CHECKPOINT_FILE}")):
            try:
                meta, arrays = persistence.read(path)
                mapper = self._mapper(MapSettings(**meta["settings"]))
                persistence.restore_into(mapper, meta, arrays)
            except (FruitmapError, KeyError, ValueError) as error:
                _log.error("not restored: %s (%s)", path, error)
                continue
            info = SessionInfo.from_meta(meta["session"]["info"])
            session = Session(
                info,
                mapper,
                folder=path.parent,
                checkpoint_every_frames=self.settings.checkpoint_every_frames,
            )
            session.frames_rejected = meta["session"]["frames_rejected"]
            session.state = SessionState(meta["session"]["state"])
            with self._lock:
                self._sessions[info.session_id] = session
            mapper.requeue_pending()
            if session.state is SessionState.CLOSED:
                session.watchers.end()
            restored += 1
            _log.info("restored session %s (frame %s)", info.session_id, mapper.last_frame_index)
        return restored

    def end_watches(self) -> None:
        """Ends every WatchFruits stream (before a server stops: they would hold its grace)."""
        for session in self.list():
            session.watchers.end()

    def shutdown(self) -> None:
        """Writes every session's checkpoint and stops the completion workers."""
        for session in self.list():
            session.checkpoint(wait=True)
            session.mapper.shutdown()

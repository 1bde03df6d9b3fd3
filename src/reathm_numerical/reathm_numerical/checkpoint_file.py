"""Checkpoint files of the numerical substructure: a restarted ``numerical_substructure`` node
resumes the mooring's state (issue 11, item 2: MoorDyn's ``Serialize`` / ``Deserialize`` every
configured interval; thesis 2.2.3, Fig. 2.6: the numerical substructure's state is part of the
hybrid test's state).

What is saved is a :class:`reathm_numerical.substructure.SubstructureStepperCheckpoint`: the
model's checkpoint (MoorDyn's serialised system and its clock, or the linear model's clock)
and the pose stepper's own state (last stamp, the velocity estimator's window, gap counter).

The file. One line of magic (:data:`MAGIC`), one line of JSON header, then the payload, the
pickled snapshot::

    REATHM-SUBSTRUCTURE-CHECKPOINT
    {"format": 1, "model": "moordyn", "configuration": "<sha256>", "time": 12.345,
     "payload_bytes": 48421, "payload_sha256": "<sha256>"}
    <payload_bytes bytes of pickle>

``configuration`` is the digest of the configuration that built the stepper
(:func:`reathm_numerical.config.checkpoint_settings_from_params`: the ``numerical.*`` keys and
the MoorDyn input file's content); a file of another configuration, model or format version
is refused, and so is a truncated or corrupt one, each with a :class:`CheckpointFileError`
naming the file. The payload is read with an unpickler that builds only the dataclasses of
``reathm_numerical``'s modules already imported (the checkpoint classes), no other global: a
file placed by someone else cannot run code.

Writes are atomic (:func:`reathm_common.output.atomic_write_bytes`: a temporary file beside
the target, flushed to disk, renamed over it): a crash while saving leaves the previous
checkpoint whole (at worst a hidden temporary file beside it). :class:`CheckpointWriter`
writes on a thread of its own, so the pose callback pays only for the snapshot (MoorDyn's
``Serialize``, 0.4-0.6 ms median for the barge's three chains, ~48 kB) and not for pickling,
hashing and the flush to disk (5-30 ms here, more on a busy disk).
"""
from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import pickle
import sys
import threading
import time as wall_clock
from dataclasses import dataclass
from pathlib import Path

from reathm_common.output import atomic_write_bytes

from reathm_numerical.substructure import SubstructureStepper, SubstructureStepperCheckpoint

__all__ = ["CheckpointFileError", "CheckpointSettings", "CheckpointHeader", "CheckpointSave",
           "CheckpointWriter", "encode_checkpoint", "write_checkpoint", "read_checkpoint",
           "read_checkpoint_header", "resume_stepper", "FORMAT_VERSION", "MAGIC"]

#: The version of the file layout and of the snapshot's classes this module writes and reads.
FORMAT_VERSION = 1
#: The first line of every checkpoint file.
MAGIC = b"REATHM-SUBSTRUCTURE-CHECKPOINT\n"
#: The longest header line read, bytes (a header is about 250).
_MAX_HEADER_BYTES = 4096
_PICKLE_PROTOCOL = 5


class CheckpointFileError(ValueError):
    """A checkpoint file that cannot be used: missing, unreadable, truncated or corrupt, of
    another format version, model or configuration. The message names the file."""

    def __init__(self, path: str | Path, problem: str):
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"checkpoint file {self.path}: {problem}")


@dataclass(frozen=True)
class CheckpointSettings:
    """The ``numerical.checkpoint.*`` keys
    (:func:`reathm_numerical.config.checkpoint_settings_from_params`).

    Attributes:
        path: the checkpoint file.
        interval: s of pose time between two saves, > 0.
        resume: restore from ``path`` at start-up when it exists.
        model: ``numerical.mooring.model``, written into and checked against the header.
        configuration: the configuration's digest (hex sha256), idem.
    """

    path: Path
    interval: float
    resume: bool
    model: str
    configuration: str


@dataclass(frozen=True)
class CheckpointHeader:
    """A checkpoint file's header line."""

    format: int
    model: str
    configuration: str
    time: float | None
    payload_bytes: int
    payload_sha256: str


def encode_checkpoint(snapshot: SubstructureStepperCheckpoint, model: str,
                      configuration: str) -> bytes:
    """The bytes of a checkpoint file holding ``snapshot`` (module docstring)."""
    if not isinstance(snapshot, SubstructureStepperCheckpoint):
        raise TypeError(f"snapshot must be a SubstructureStepperCheckpoint, "
                        f"got {type(snapshot).__name__}")
    payload = pickle.dumps(snapshot, protocol=_PICKLE_PROTOCOL)
    header = {"format": FORMAT_VERSION, "model": str(model), "configuration": str(configuration),
              "time": snapshot.last_time, "payload_bytes": len(payload),
              "payload_sha256": hashlib.sha256(payload).hexdigest()}
    return MAGIC + json.dumps(header).encode("ascii") + b"\n" + payload


def write_checkpoint(path: str | Path, snapshot: SubstructureStepperCheckpoint, model: str,
                     configuration: str) -> int:
    """Write ``snapshot`` to ``path`` atomically (temporary file beside it, flush, rename);
    the file's size in bytes. OSError when it cannot be written (the previous file stays)."""
    data = encode_checkpoint(snapshot, model, configuration)
    atomic_write_bytes(path, data)
    return len(data)


def _read_bytes(path: Path) -> bytes:
    if not path.exists():
        raise CheckpointFileError(path, "does not exist")
    if not path.is_file():
        raise CheckpointFileError(path, "is not a regular file")
    try:
        return path.read_bytes()
    except OSError as error:
        raise CheckpointFileError(path, f"cannot be read: {error.strerror or error}") from None


def _parse_header(path: Path, data: bytes) -> tuple[CheckpointHeader, bytes]:
    """The header and the payload that follows it (checked: present, whole, its checksum)."""
    if not data.startswith(MAGIC):
        what = "is empty" if not data else "is not a substructure checkpoint (no header line)"
        raise CheckpointFileError(path, what)
    end = data.find(b"\n", len(MAGIC), len(MAGIC) + _MAX_HEADER_BYTES)
    if end < 0:
        raise CheckpointFileError(path, "is truncated or corrupt: its header line has no end")
    try:
        fields = json.loads(data[len(MAGIC):end].decode("ascii"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointFileError(path, f"is corrupt: its header does not parse ({error})") \
            from None
    if not isinstance(fields, dict):
        raise CheckpointFileError(path, "is corrupt: its header is not a JSON object")
    version = fields.get("format")
    if version != FORMAT_VERSION:
        raise CheckpointFileError(path, f"is of checkpoint format {version!r}; this version "
                                        f"reads format {FORMAT_VERSION} only")
    try:
        header = CheckpointHeader(
            format=version, model=_typed(fields, "model", str),
            configuration=_typed(fields, "configuration", str),
            time=None if fields.get("time") is None else float(_typed(fields, "time", float)),
            payload_bytes=_typed(fields, "payload_bytes", int),
            payload_sha256=_typed(fields, "payload_sha256", str))
    except (KeyError, TypeError) as error:
        raise CheckpointFileError(path, f"is corrupt: header field {error}") from None
    payload = data[end + 1:]
    if len(payload) != header.payload_bytes:
        problem = "is truncated" if len(payload) < header.payload_bytes else "is corrupt"
        raise CheckpointFileError(path, f"{problem}: {len(payload)} bytes of payload where its "
                                        f"header says {header.payload_bytes}")
    if hashlib.sha256(payload).hexdigest() != header.payload_sha256:
        raise CheckpointFileError(path, "is corrupt: its payload does not match the header's "
                                        "checksum")
    return header, payload


def _typed(fields: dict, name: str, kind: type) -> object:
    if name not in fields:
        raise KeyError(f"'{name}' missing")
    value = fields[name]
    numeric = kind is float and isinstance(value, int) and not isinstance(value, bool)
    if not (isinstance(value, kind) and not isinstance(value, bool)) and not numeric:
        raise TypeError(f"'{name}' is {value!r}, not {kind.__name__}")
    if kind is float and not math.isfinite(value):
        raise TypeError(f"'{name}' is {value!r}, not finite")
    return value


def read_checkpoint_header(path: str | Path) -> CheckpointHeader:
    """The header of the checkpoint file at ``path`` (the file checked whole: size and
    checksum); CheckpointFileError naming the file."""
    path = Path(path)
    return _parse_header(path, _read_bytes(path))[0]


class _CheckpointUnpickler(pickle.Unpickler):
    """Builds the dataclasses of reathm_numerical's imported modules, nothing else."""

    def find_class(self, module: str, name: str) -> type:
        owner = sys.modules.get(module)
        if (module == "reathm_numerical" or module.startswith("reathm_numerical.")) \
                and owner is not None:
            found = getattr(owner, name, None)
            if isinstance(found, type) and dataclasses.is_dataclass(found):
                return found
        raise pickle.UnpicklingError(f"{module}.{name} is not a checkpoint class")


def read_checkpoint(path: str | Path, model: str,
                    configuration: str) -> SubstructureStepperCheckpoint:
    """The snapshot in the checkpoint file at ``path``, saved by a stepper of ``model``
    (``numerical.mooring.model``) and ``configuration`` (its digest). CheckpointFileError
    naming the file: missing, unreadable, truncated or corrupt, of another format version,
    model or configuration."""
    path = Path(path)
    header, payload = _parse_header(path, _read_bytes(path))
    if header.model != model:
        raise CheckpointFileError(path, f"holds the state of the '{header.model}' model; this "
                                        f"configuration runs '{model}' "
                                        f"(numerical.mooring.model)")
    if header.configuration != configuration:
        raise CheckpointFileError(
            path, f"was saved by another configuration (digest {header.configuration[:12]}, "
                  f"this one {configuration[:12]}): the numerical.* keys, the pose period or "
                  f"the MoorDyn file differ; start fresh (numerical.checkpoint.resume: false) "
                  f"or point numerical.checkpoint.path at another file")
    try:
        snapshot = _CheckpointUnpickler(io.BytesIO(payload)).load()
    except Exception as error:    # whatever a damaged pickle raises
        raise CheckpointFileError(path, f"is corrupt: its payload does not load "
                                        f"({type(error).__name__}: {error})") from None
    if not isinstance(snapshot, SubstructureStepperCheckpoint):
        raise CheckpointFileError(path, f"is corrupt: it holds a {type(snapshot).__name__}, "
                                        f"not a SubstructureStepperCheckpoint")
    return snapshot


def resume_stepper(stepper: SubstructureStepper,
                   settings: CheckpointSettings) -> SubstructureStepperCheckpoint | None:
    """Restore ``stepper`` (fresh, of the configuration of ``settings``) from the file of
    ``settings``: the snapshot restored, or None when there is no file (start fresh).
    CheckpointFileError naming the file when it exists and cannot be used; then the stepper
    is as it was."""
    path = Path(settings.path)
    if not path.exists():
        return None
    snapshot = read_checkpoint(path, settings.model, settings.configuration)
    try:
        stepper.restore(snapshot)
    except ValueError as error:
        raise CheckpointFileError(path, f"does not fit this configuration: {error}") from None
    return snapshot


@dataclass(frozen=True)
class CheckpointSave:
    """The outcome of one save by a :class:`CheckpointWriter`.

    Attributes:
        time: the snapshot's pose time (its last stamp), s.
        size: bytes written (0 when it failed).
        seconds: wall-clock time encoding and writing took (pickle, checksum, write, flush,
            rename), s.
        error: why it failed, None when it was saved.
    """

    time: float | None
    size: int
    seconds: float
    error: str | None = None


def _lower_own_priority() -> None:
    """Put the calling thread under the normal scheduler: a node made real-time
    (reathm_common.realtime, every thread of the process) must not have its disk writes
    compete at the loop's priority (Linux: sched_setscheduler on 0 is the calling thread)."""
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass    # refused: the writes keep the thread's priority, still correct


class CheckpointWriter:
    """Writes snapshots to one checkpoint file on a thread of its own.

    :meth:`submit` returns at once; the thread encodes and writes the snapshot
    (:func:`write_checkpoint`). A snapshot submitted while the previous one is still being
    written waits; one submitted while another is still waiting replaces it (the newer state
    is the one to keep; counted in :attr:`superseded`). A failed write is an outcome
    (:attr:`last` with its error), never an exception in the caller. Writes run under the
    normal scheduler even in a real-time node.

    Args:
        path: the checkpoint file.
        model: ``numerical.mooring.model``, for the header.
        configuration: the configuration's digest, for the header.
    """

    def __init__(self, path: str | Path, model: str, configuration: str):
        self.path = Path(path)
        self.model = model
        self.configuration = configuration
        self.saves = 0
        self.failures = 0
        self.superseded = 0
        self._last: CheckpointSave | None = None
        self._last_saved: CheckpointSave | None = None
        self._pending: SubstructureStepperCheckpoint | None = None
        self._writing = False
        self._closing = False
        self._condition = threading.Condition()
        self._thread = threading.Thread(target=self._run, name="checkpoint_writer", daemon=True)
        self._thread.start()

    @property
    def last(self) -> CheckpointSave | None:
        """The outcome of the latest save, good or failed (None before the first)."""
        with self._condition:
            return self._last

    @property
    def last_saved(self) -> CheckpointSave | None:
        """The latest save that succeeded (None before the first)."""
        with self._condition:
            return self._last_saved

    def submit(self, snapshot: SubstructureStepperCheckpoint) -> None:
        """Have ``snapshot`` written (returns at once)."""
        if not isinstance(snapshot, SubstructureStepperCheckpoint):
            raise TypeError(f"snapshot must be a SubstructureStepperCheckpoint, "
                            f"got {type(snapshot).__name__}")
        with self._condition:
            if self._closing:
                raise RuntimeError("the checkpoint writer is closed")
            if self._pending is not None:
                self.superseded += 1
            self._pending = snapshot
            self._condition.notify_all()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until every submitted snapshot is written (or failed); False on timeout."""
        with self._condition:
            return self._condition.wait_for(
                lambda: self._pending is None and not self._writing, timeout)

    def close(self, timeout: float | None = 10.0) -> bool:
        """Write what is waiting, then end the thread; False if that took beyond
        ``timeout``."""
        finished = self.wait(timeout)
        with self._condition:
            self._closing = True
            self._condition.notify_all()
        self._thread.join(timeout)
        return finished and not self._thread.is_alive()

    def _run(self) -> None:
        while True:
            with self._condition:
                self._condition.wait_for(lambda: self._pending is not None or self._closing)
                if self._pending is None:
                    return
                snapshot, self._pending = self._pending, None
                self._writing = True
            _lower_own_priority()
            started = wall_clock.perf_counter()
            try:
                size = write_checkpoint(self.path, snapshot, self.model, self.configuration)
                error = None
            except Exception as failure:   # a save must never take the node down
                size, error = 0, f"cannot write {self.path}: {type(failure).__name__}: {failure}"
            outcome = CheckpointSave(snapshot.last_time, size,
                                     wall_clock.perf_counter() - started, error)
            with self._condition:
                self._last = outcome
                if error is None:
                    self.saves += 1
                    self._last_saved = outcome
                else:
                    self.failures += 1
                self._writing = False
                self._condition.notify_all()

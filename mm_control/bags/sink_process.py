"""A ``BagSink`` in a process of its own: ``SinkProcess`` (the recorder's side) and ``main``
(the writer process, ``python -m mm_control.bags.sink_process``).

Why. A recorder that shares its process with the graph (``mm_stack``, ``LockstepGraph``,
``mm_arm run``) would spend ~60 us of every 1 ms sample giving eight messages their log times
and writing them through the ``mcap`` writer (~7 us a message: ``bench/bench_recording.py``), on
the graph's one interpreter (the GIL: a thread would not run beside it). rosbag2 hands its
messages to a writer thread of its own for the same reason. Here the recorder sends each
poll's batch, pickled (~0.4 us a message), through a pipe to a writer process on the other
core, which does the rest (``mm_control.bags.sink.BagSink``): the bag's bytes are the same as
when the recorder writes it itself.

Protocol: frames of a 4-byte little-endian length and a pickle, one way each. To the writer:
``("open", path, use_sim_time, options)`` first, then ``("declare", topic,
msgtype, offered, add_now)``, ``("take", batch)``, ``("write_now", topic, ns, data)``,
``("stats",)``, ``("close",)``. Back: ``("opened", mcap_path)``, ``("stats", counts)``,
``("closed", counts)`` or ``("error", text)`` (the writer has closed what it could and exits).

Ends. ``close`` waits for the writer to close the bag. If the recorder's process dies (even by
``kill -9``), the writer reads the end of its pipe and closes the bag itself: what it received
is kept, summary and ``metadata.yaml`` included. The writer ignores SIGINT and SIGTERM (a Ctrl-C
reaches the whole process group): the recorder closes it.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import queue
import signal
import struct
import subprocess
import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from mm_control.bags.sink import BagSink, Received
from mm_control.bags.writer import DEFAULT_CHUNK_PERIOD, BackgroundFile, msgdef_and_hash

_LENGTH = struct.Struct("<I")
REPLY_TIMEOUT = 60.0  # s wall: opening (interpreter start, ~0.3 s) or closing a large bag


class BagWriterProcessError(RuntimeError):
    """The writer process failed (its message says why) or is gone."""


def _read_frame(stream: IO[bytes]) -> Any:
    """The next frame's object, or None at the end of the stream."""
    head = stream.read(_LENGTH.size)
    if len(head) < _LENGTH.size:
        return None
    (size,) = _LENGTH.unpack(head)
    body = stream.read(size)
    if len(body) < size:
        return None
    return pickle.loads(body)


def _frame(obj: Any) -> bytes:
    body = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    return _LENGTH.pack(len(body)) + body


def _package_root() -> str:
    """The directory that holds ``mm_control``: the writer imports it from there too (a
    bench or test may have found it through its own ``sys.path``)."""
    return str(Path(__file__).resolve().parents[2])


class SinkProcess:
    """``BagSink``'s interface, carried out by a writer process (see the module docstring).

    ``take`` and ``declare`` return at once (a thread writes the pipe); the counts
    (``written``, ``message_count``, ``chunks_written``) ask the writer, or after ``close``
    are its final ones. A failure of the writer is raised by the next call.
    """

    batched = True  # messages on the wall clock are queued for the next poll, not sent one by one

    def __init__(self, path: str | Path, *, use_sim_time: bool, **options: Any) -> None:
        """A writer process with a ``BagSink(path, use_sim_time=..., **options)``
        (``chunk_bytes``, ``chunk_period``); its start-up (~0.3 s) is waited for."""
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(
            p for p in (_package_root(), env.get("PYTHONPATH", "")) if p
        )
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "mm_control.bags.sink_process"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
        )
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._pipe = BackgroundFile(self._proc.stdin, position=0)
        self._replies: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._reader = threading.Thread(
            target=self._read_replies, args=(self._proc.stdout,), name="mm_bag_replies"
        )
        self._reader.daemon = True
        self._reader.start()
        self._error: str | None = None
        self._final: dict[str, Any] | None = None
        try:
            self._send(("open", str(path), bool(use_sim_time), options))
            self.mcap_path = Path(self._reply("opened"))
        except BagWriterProcessError:
            self._end_process()  # (no zombie left behind a refused bag)
            raise

    # --- the pipe ------------------------------------------------------------------------
    def _send(self, obj: Any) -> None:
        self._raise_error()
        try:
            self._pipe.write(_frame(obj))
            self._pipe.flush()
        except (BrokenPipeError, ValueError, OSError) as err:
            raise BagWriterProcessError(f"the bag writer process is gone ({err})") from None

    def _read_replies(self, stream: IO[bytes]) -> None:
        while (reply := _read_frame(stream)) is not None:
            if reply[0] == "error":
                self._error = reply[1]
            self._replies.put(reply)
        self._replies.put(None)  # (the writer is gone)

    def _reply(self, kind: str) -> Any:
        try:
            reply = self._replies.get(timeout=REPLY_TIMEOUT)
        except queue.Empty:
            raise BagWriterProcessError(
                f"the bag writer process did not answer {kind!r} in {REPLY_TIMEOUT:.0f} s"
            ) from None
        if reply is None:
            self._replies.put(None)  # (for a later call)
            self._raise_error()
            raise BagWriterProcessError(
                f"the bag writer process ended (exit code {self._proc.wait()})"
            )
        if reply[0] == "error":
            self._error = None
            raise BagWriterProcessError(f"the bag writer process failed: {reply[1]}")
        if reply[0] != kind:
            raise BagWriterProcessError(f"the bag writer process said {reply[0]!r}, not {kind!r}")
        return reply[1]

    def _raise_error(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise BagWriterProcessError(f"the bag writer process failed: {error}")

    # --- BagSink's interface -----------------------------------------------------------
    def declare(
        self, topic: str, msgtype: str, offered: Sequence[Any] = (), add_now: bool = False
    ) -> None:
        self._send(("declare", topic, msgtype, list(offered), add_now))

    def take(self, batch: list[Received]) -> int:
        if batch:
            self._send(("take", batch))
        return len(batch)

    def write_now(self, topic: str, received_ns: int, data: bytes) -> None:
        self._send(("write_now", topic, received_ns, data))

    def maybe_flush(self) -> bool:
        """The writer writes its chunks on time itself; this only raises its failure."""
        self._raise_error()
        return False

    def stats(self) -> dict[str, Any]:
        if self._final is not None:
            return self._final
        self._send(("stats",))
        return self._reply("stats")

    @property
    def written(self) -> dict[str, int]:
        return dict(self.stats()["written"])

    @property
    def message_count(self) -> int:
        return int(self.stats()["messages"])

    @property
    def chunks_written(self) -> int:
        return int(self.stats()["chunks"])

    def close(self) -> dict[str, Any]:
        """Have the writer close the bag; its final counts (idempotent)."""
        if self._final is not None:
            return self._final
        try:
            self._send(("close",))
            self._final = self._reply("closed")
        finally:
            self._end_process()
        return self._final

    def _end_process(self) -> None:
        """Close the pipe (the writer's end of input) and wait for the writer to exit."""
        with contextlib.suppress(OSError):  # (a writer that failed: its error is raised)
            self._pipe.close()
        try:
            self._proc.wait(timeout=REPLY_TIMEOUT)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()


# --- the writer process -----------------------------------------------------------------
def _frames(stream: IO[bytes], out: queue.SimpleQueue[Any]) -> None:
    while (frame := _read_frame(stream)) is not None:
        out.put(frame)
    out.put(None)


def serve(inp: IO[bytes], out: IO[bytes]) -> int:
    """Run a ``BagSink`` on the frames read from ``inp``; replies to ``out``. 0 when closed
    (by ``close`` or at the end of ``inp``), 1 after a failure."""
    frames: queue.SimpleQueue[Any] = queue.SimpleQueue()
    threading.Thread(target=_frames, args=(inp, frames), daemon=True).start()
    sink: BagSink | None = None
    idle = DEFAULT_CHUNK_PERIOD / 2

    def reply(obj: Any) -> None:
        out.write(_frame(obj))
        out.flush()

    try:
        while True:
            try:
                frame = frames.get(timeout=idle)
            except queue.Empty:  # no message for a while: the open chunk goes out on time
                if sink is not None:
                    sink.maybe_flush()
                continue
            if frame is None:  # the recorder's process is gone: keep what it sent
                if sink is not None:
                    sink.close()
                    print(
                        f"[WARN] [mm_bag_writer]: the recorder is gone; closed {sink.mcap_path}",
                        file=sys.stderr,
                        flush=True,
                    )
                return 0
            kind, *args = frame
            if kind == "take":
                assert sink is not None
                sink.take(args[0])
                sink.maybe_flush()
            elif kind == "write_now":
                assert sink is not None
                sink.write_now(*args)
                sink.maybe_flush()
            elif kind == "declare":
                assert sink is not None
                msgdef_and_hash(args[1])  # (kept: the topic's first message does not wait)
                sink.declare(*args)
            elif kind == "open":
                path, use_sim_time, options = args
                sink = BagSink(path, use_sim_time=use_sim_time, **options)
                idle = min(sink.bag.chunk_period / 2, idle)
                reply(("opened", str(sink.mcap_path)))
            elif kind == "stats":
                assert sink is not None
                reply(("stats", sink.stats()))
            elif kind == "close":
                assert sink is not None
                reply(("closed", sink.close()))
                return 0
            else:
                raise ValueError(f"unknown request {kind!r}")
    except Exception as err:  # said to the recorder (raised there), and what can be kept is
        with contextlib.suppress(OSError):
            reply(("error", f"{type(err).__name__}: {err}"))
        if sink is not None:
            with contextlib.suppress(Exception):  # (the bag may be what failed)
                sink.close()
        return 1


def main() -> None:
    # A Ctrl-C or a SIGTERM to the process group reaches this process too: the recorder closes
    # the bag through the pipe (or, if it is gone, the pipe's end does).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    out = sys.stdout.buffer
    sys.stdout = sys.stderr  # (stdout carries frames only)
    code = serve(sys.stdin.buffer, out)
    # The bag is closed; the pipe's reader thread may still wait on stdin, which the
    # interpreter's shutdown cannot take from it: end here.
    sys.stderr.flush()
    out.flush()
    os._exit(code)


if __name__ == "__main__":
    main()

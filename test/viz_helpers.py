"""Shared by the scene tests: a short recorded ``mm_arm run``, and a Foxglove WebSocket client."""

from __future__ import annotations

import asyncio
import json
import os
import struct
import subprocess
import sys
import threading
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def record_step_run(out: Path, duration: float = 2.2) -> Path:
    """``mm_arm run`` of the 5 deg step (at 1.5 s) to ``duration`` s, recorded; its bag."""
    text = (ROOT / "config" / "scenarios" / "step_5deg.yaml").read_text()
    text = text.replace("duration: 3.5", f"duration: {duration}").replace(
        "controller_config: controllers.yaml",
        f"controller_config: {ROOT / 'config' / 'controllers.yaml'}",
    )
    scenario = out / "step.yaml"
    scenario.write_text(text)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "mm_control.cli", "run", str(scenario), "-o", str(out / "r")]
    proc = subprocess.run(
        [*cmd, "--no-plots"], capture_output=True, text=True, env=env, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out / "r" / "bag"


class FoxgloveClient:
    """A Foxglove WebSocket client in a thread of its own: subscribes to ``topics`` once they
    are advertised and keeps every (topic, log time, payload) it receives."""

    def __init__(self, port: int, topics: set[str]) -> None:
        self.port, self.topics = port, topics
        self.channels: dict[str, dict] = {}
        self.received: list[tuple[str, int, bytes]] = []
        self.subscribed = threading.Event()
        self._stop = threading.Event()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as err:  # (reported by the test)
            self.error = err

    async def _main(self) -> None:
        import websockets

        url = f"ws://127.0.0.1:{self.port}"
        async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"]) as ws:
            by_sub: dict[int, str] = {}
            while not self._stop.is_set():
                try:
                    msg = await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    continue
                if isinstance(msg, str):
                    op = json.loads(msg)
                    if op.get("op") != "advertise":
                        continue
                    subs = []
                    for ch in op["channels"]:
                        self.channels[ch["topic"]] = ch
                        if ch["topic"] in self.topics:
                            sub_id = len(by_sub) + 1
                            by_sub[sub_id] = ch["topic"]
                            subs.append({"id": sub_id, "channelId": ch["id"]})
                    if subs:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    if set(by_sub.values()) >= self.topics:
                        self.subscribed.set()
                elif msg[0] == 0x01:  # message data: subscription id, log time, payload
                    sub_id, log_ns = struct.unpack_from("<IQ", msg, 1)
                    self.received.append((by_sub[sub_id], log_ns, bytes(msg[13:])))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5.0)

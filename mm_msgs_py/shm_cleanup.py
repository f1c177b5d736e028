"""Leave no shared-memory file behind: remove this process's orphaned Fast DDS segments.

Fast DDS removes a participant's own segment when it closes, but the segments of the ports it
listened on (``/dev/shm/fastdds_port<N>``) stay when the last user goes: harmless (the next
participant on that port reuses them) but litter. ``orphaned_segments_removed(mapped)``, called
after ``rclpy`` has shut down, removes each Fast DDS file this process had mapped that nobody
maps or holds open any more and whose ``_el`` lock file (if any) nobody holds: the same
"zombie" test Fast DDS applies itself (``fastdds shm clean``). Files of other users' processes,
which /proc does not show, are left alone by the lock test.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

SHM = Path("/dev/shm")
PREFIX = "fastdds_"


def mapped_segments(pid: int | str = "self") -> set[Path]:
    """The Fast DDS files in /dev/shm that a process maps or holds open now."""
    found: set[Path] = set()
    try:
        for line in Path(f"/proc/{pid}/maps").read_text().splitlines():
            path = line.split(maxsplit=5)[-1] if line.count(" ") >= 5 else ""
            if path.startswith(str(SHM / PREFIX)):
                found.add(Path(path.removesuffix(" (deleted)")))
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith(str(SHM / PREFIX)):
                found.add(Path(target))
    except OSError:
        pass
    return found


def in_use_by_others(names: set[Path]) -> set[Path]:
    """Those of ``names`` another live process maps or holds open, or whose lock is held."""
    me = str(os.getpid())
    used: set[Path] = set()
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit() and proc.name != me:
            used |= mapped_segments(proc.name) & names
    locked = {
        p for p in names if not p.name.endswith("_el") and not _lock_is_free(Path(f"{p}_el"))
    }
    return used | locked


def _lock_is_free(lock: Path) -> bool:
    try:
        fd = os.open(lock, os.O_RDWR)
    except FileNotFoundError:
        return True
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        fcntl.flock(fd, fcntl.LOCK_UN)
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


def orphaned_segments_removed(mapped: set[Path]) -> list[Path]:
    """Remove the orphans among ``mapped`` (see the module docstring); the removed files."""
    segments = {p for p in mapped if p.exists() and not p.name.endswith("_el")}
    if not segments:
        return []
    removed = []
    busy = in_use_by_others(segments | {Path(f"{p}_el") for p in segments})
    for segment in sorted(segments):
        lock = Path(f"{segment}_el")
        if segment in busy or lock in busy:
            continue
        for path in (segment, lock, SHM / f"sem.{segment.name}_mutex"):
            try:
                path.unlink()
                removed.append(path)
            except FileNotFoundError:
                pass
            except OSError:
                break
    return removed

"""The command line's checks that every subcommand shares: typed option values with a stated
range, duplicate keys refused, and the lock by which a run owns its ``--out``.

A converter is given to argparse as ``type=``: ``p.add_argument("--seed", type=SEED)``;
argparse then refuses a bad value with one line naming the option, exit status 2, before
anything runs. A new option of any command fits in the same way (``type=number(0, 50)``).

:func:`owned_out` is a context manager around the part of a run that writes ``--out``: it holds
an exclusive :func:`fcntl.flock` on ``DIR/.lvs.lock`` (for a file output, ``FILE.lock``
beside it), so a second run on the same output is refused with one line while the first runs.
The kernel drops the lock when its process dies, however it dies, so a dead run never leaves a
lock that blocks; the file itself is removed when the run ends (and the folder, when the run
made it and left it empty).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
from collections.abc import Callable, Iterable, Iterator

__all__ = ["number", "whole", "SEED", "WORKERS", "MAX_WORKERS", "unique_keys", "owned_out",
           "OutputBusyError", "refuse_unused", "SET_RANGES", "check_set",
           "check_camera_turn"]

#: The most worker processes any command starts (``lvs sweep``, ``lvs experiment``).
MAX_WORKERS = 64


def number(lo: float, hi: float, unit: str = "") -> Callable[[str], float]:
    """An argparse ``type``: a finite float in ``[lo, hi]``."""
    def convert(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            x = math.nan
        if not (math.isfinite(x) and lo <= x <= hi):
            raise argparse.ArgumentTypeError(f"{text}: use a number from {lo:g} to {hi:g}{unit}")
        return x
    convert.__name__ = "number"
    return convert


def whole(lo: int, hi: int) -> Callable[[str], int]:
    """An argparse ``type``: a whole number in ``[lo, hi]``."""
    def convert(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            n = None
        if n is None or not lo <= n <= hi:
            raise argparse.ArgumentTypeError(f"{text}: use a whole number from {lo} to {hi}")
        return n
    convert.__name__ = "whole number"
    return convert


#: A seed: numpy's generators take 0 .. 2**32 - 1 for every random source of a run.
SEED = whole(0, 2**32 - 1)
#: Worker processes.
WORKERS = whole(1, MAX_WORKERS)


def unique_keys(option: str, specs: Iterable[str], sep: str = ",") -> None:
    """Refuse ``KEY=VALUE`` lists that give one key twice (the last would silently win).

    ``specs`` are the option's values; each is split at ``sep`` (after a ``kind:`` prefix,
    e.g. ``occlusion:start=1,start=2``)."""
    for spec in specs:
        body = spec.split(":", 1)[1] if ":" in spec.split("=", 1)[0] else spec
        seen: set[str] = set()
        for item in body.split(sep):
            key = item.split("=", 1)[0].strip()
            if key and key in seen:
                raise ValueError(f"{option} '{spec}': {key} is given twice; give each key once")
            seen.add(key)


#: The range of every ``--set KEY=VALUE`` geometry key (mm, deg; ``sensor_mm`` each side);
#: ``resolution`` is checked by the geometry itself (16 to 4096 pixels a side).
SET_RANGES = {"Lu_mm": (50.0, 2000.0), "Lf_mm": (50.0, 2000.0), "W_mm": (-2000.0, 2000.0),
              "K_mm": (-2000.0, 2000.0), "G_mm": (-2000.0, 2000.0), "baseline_mm": (10.0, 1000.0),
              "focal_mm": (0.5, 100.0), "sensor_mm": (0.5, 50.0), "pan_limit_deg": (1.0, 90.0),
              "neck_limit_deg": (0.0, 180.0)}


def check_set(items: Iterable[str], option: str = "--set") -> list[str]:
    """Refuse ``--set`` values out of :data:`SET_RANGES` and keys given twice; returns the items
    (the geometry reports unknown keys and malformed values)."""
    items = list(items)
    seen: set[str] = set()
    for item in items:
        key, _, value = item.partition("=")
        key = key.strip()
        if key in seen:
            raise ValueError(f"{option} {key}: given twice; give each key once")
        seen.add(key)
        if key not in SET_RANGES:
            continue
        lo, hi = SET_RANGES[key]
        try:
            xs = [float(v) for v in value.lower().split("x")] if key == "sensor_mm" else [float(value)]
        except ValueError:
            continue  # the geometry names the malformed value
        if not all(math.isfinite(x) for x in xs):
            continue
        if not all(lo <= x <= hi for x in xs):
            raise ValueError(f"{option} {item}: out of range; use {lo:g} to {hi:g}")
    return items


def check_camera_turn(text: str | None, option: str = "--camera-turn") -> None:
    """A pan disturbance within what the pans and the frame rate allow: amplitude 0 to 30 deg,
    frequency 0 to 15 Hz (half the 30 Hz frame rate)."""
    if text is None:
        return
    parts = text.split(",")
    try:
        amp, freq = float(parts[0]), float(parts[1])
    except (ValueError, IndexError):
        return  # CameraTurn.parse names the malformed value
    if not (0 <= amp <= 30 and 0 <= freq <= 15):
        raise ValueError(f"{option} {text}: amplitude 0 to 30 deg and frequency 0 to 15 Hz (half the "
                         "frame rate), for example 5,1")


def refuse_unused(option: str, given: bool, applies: bool, why: str) -> None:
    """Refuse an option that was given but does nothing in this run (one line naming it)."""
    if given and not applies:
        raise ValueError(f"{option}: {why}")


class OutputBusyError(ValueError):
    """Another running ``lvs`` holds the lock of this output."""


@contextlib.contextmanager
def owned_out(option: str, path: str | os.PathLike, directory: bool = True) -> Iterator[None]:
    """Hold the lock of an output (a folder, or with ``directory=False`` a file) for a block.

    Raises :class:`OutputBusyError` at once, without waiting, when another live process holds it.
    """
    import fcntl

    path = os.fspath(path)
    lock = os.path.join(path, ".lvs.lock") if directory else f"{path}.lock"
    made = directory and not os.path.isdir(path)
    if made:
        os.makedirs(path, exist_ok=True)
    while True:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            try:
                pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "another process"
            except OSError:
                pid = "another process"
            os.close(fd)
            raise OutputBusyError(f"{option} {path}: in use by a running lvs (pid {pid}); wait for "
                                  "it to end or give another output") from None
        try:  # the lock file a finishing run removed while this one opened it: take the new one
            if os.stat(lock).st_ino == os.fstat(fd).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                os.unlink(lock)
            if made:  # a run refused before it wrote anything leaves no empty folder either
                with contextlib.suppress(OSError):
                    os.rmdir(path)
    finally:
        os.close(fd)

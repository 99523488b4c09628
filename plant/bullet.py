"""PyBullet, imported once with its C-level output silenced, and the simulator's client.

pybullet prints on the process's file descriptors, not through Python's ``sys.stdout``: its
build time when imported, ``argv[0]=`` when a client connects, the EGL plugin's vendor string
when it loads and its goodbye when it disconnects. :func:`quiet_fds` sends those descriptors
to ``/dev/null`` for a block. The simulator's modules import ``pybullet`` from here, so that
it is imported once, quietly.
"""

from __future__ import annotations

import functools
import inspect
import os
import sys
from contextlib import contextmanager

__all__ = ["Client", "pybullet", "quiet_fds"]


@contextmanager
def quiet_fds(fds: tuple[int, ...] = (2,)):
    """Send C-level output on the file descriptors ``fds`` to ``/dev/null`` for the block
    (Python's ``sys.stderr`` redirection does not catch what a C extension prints)."""
    sys.stdout.flush()
    sys.stderr.flush()
    devnull = os.open(os.devnull, os.O_WRONLY)
    saved = [os.dup(fd) for fd in fds]
    try:
        for fd in fds:
            os.dup2(devnull, fd)
        yield
    finally:
        for fd, s in zip(fds, saved, strict=True):
            os.dup2(s, fd)
            os.close(s)
        os.close(devnull)


with quiet_fds():  # pybullet prints "pybullet build time: ..." on stderr when imported
    import pybullet
    from pybullet_utils import bullet_client


class Client(bullet_client.BulletClient):
    """pybullet_utils' client with every pybullet function bound to its client id once, when
    it connects: a call is one instance attribute lookup, where ``BulletClient.__getattr__``
    runs ``inspect.isbuiltin`` and builds a new ``functools.partial`` on every call
    (docs/decisions.md, Plant). ``disconnect`` still goes through ``__getattr__``, which marks
    the client closed.

    Parameters
    ----------
    connection_mode : int
        ``pybullet.DIRECT`` (no GUI) for the simulator.
    """

    def __init__(self, connection_mode: int) -> None:
        super().__init__(connection_mode=connection_mode)
        for name, f in vars(pybullet).items():
            if name != "disconnect" and inspect.isbuiltin(f):
                self.__dict__[name] = functools.partial(f, physicsClientId=self._client)

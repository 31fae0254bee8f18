"""Work around lost wake-ups when notebooks are executed with widgets.

nbclient waits for a kernel's replies with ``await socket.poll(timeout)`` on an asyncio
zmq socket. With ipywidgets outputs, that poll sometimes does not wake up when the
reply arrives, and only finds it when its timeout runs out (reported upstream as
jupyter/nbclient#312): every such cell then takes the whole execution timeout
(1200 s in the book) although it finished in a second. Polling in short slices finds
the waiting message within a fraction of a second; the overall timeout is unchanged.

Applied only where notebooks execute: by the book's Sphinx extension (myst-nb executes
them in the Sphinx process) and by ``notebooks/conftest.py`` (nbmake executes them in
the pytest process, and pytest loads that file only when it collects ``notebooks/``).
"""

from __future__ import annotations

import time
from queue import Empty

SLICE_S = 0.2

# Replaces jupyter_client 8.10's AsyncZMQSocketChannel.get_msg as nbclient 0.11 calls it;
# another version may have fixed the wake-up or changed the method: check before use.
WRITTEN_FOR = {"jupyter_client": (8, 10), "nbclient": (0, 11)}


def _versions() -> dict:
    import jupyter_client
    import nbclient

    return {"jupyter_client": tuple(jupyter_client.version_info[:2]),
            "nbclient": tuple(int(v) for v in nbclient.__version__.split(".")[:2])}


def apply() -> None:
    """Patch ``AsyncZMQSocketChannel.get_msg`` (once); raises ``RuntimeError`` when the
    installed jupyter_client or nbclient is not the version this was written for."""
    from jupyter_client.channels import AsyncZMQSocketChannel

    found = _versions()
    if found != WRITTEN_FOR:
        raise RuntimeError(
            "book/_ext/zmq_poll.py was written for "
            + ", ".join(f"{k} {'.'.join(map(str, v))}" for k, v in WRITTEN_FOR.items())
            + "; found " + ", ".join(f"{k} {'.'.join(map(str, v))}" for k, v in found.items())
            + ": check whether jupyter/nbclient#312 still needs it, then update WRITTEN_FOR")
    if getattr(AsyncZMQSocketChannel.get_msg, "_sliced", False):
        return

    async def get_msg(self, timeout: float | None = None):
        """Gets a message if there is one that is ready (polled in short slices)."""
        assert self.socket is not None
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            step = SLICE_S if deadline is None else max(0.0, min(SLICE_S, deadline - time.monotonic()))
            if await self.socket.poll(int(step * 1000)):
                return await self._recv()
            if deadline is not None and time.monotonic() >= deadline:
                raise Empty

    get_msg._sliced = True
    get_msg.__doc__ = AsyncZMQSocketChannel.get_msg.__doc__
    AsyncZMQSocketChannel.get_msg = get_msg

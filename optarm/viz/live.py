"""A live meshcat viewer: a server process bound to 127.0.0.1, fed over ZeroMQ."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from optarm._validate import as_int
from optarm.errors import InputError

__all__ = ["LiveViewer", "viewer_js"]

def viewer_js() -> str:
    """Meshcat's viewer (JavaScript), to inline in pages."""
    import meshcat

    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()


class LiveViewer:
    """A meshcat server process bound to 127.0.0.1, and a ZeroMQ connection to it."""

    def __init__(self, port: int | None = None):
        """Start the server.

        Args:
            port: the web server's port, 1 to 65535 (None or 0: the first free one from 7000).

        Raises:
            InputError: a port out of range, or one the server cannot listen on (in use).
        """
        import zmq

        args = [sys.executable, "-m", "optarm._meshcat_server", "--parent", str(os.getpid())]
        if port is not None and port != 0:
            args += ["--port", str(as_int("port", port, "viz.LiveViewer", 1, 65535))]
        self.process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True)
        line = self.process.stdout.readline().split()
        if len(line) != 2:
            self.process.kill()
            errors = self.process.stderr.read().strip().splitlines()
            reason = next((e.removeprefix("error: ") for e in errors if e.startswith("error:")),
                          errors[-1] if errors else "no message")
            raise InputError(f"The meshcat server did not start: {reason}.")
        self.zmq_url, self.url = line
        self.socket = zmq.Context.instance().socket(zmq.REQ)
        self.socket.connect(self.zmq_url)

    def send_packed(self, kind: str, path: str, packed: bytes) -> None:
        """Send one msgpack-packed meshcat command and wait for the server's answer."""
        self.socket.send_multipart([kind.encode(), path.encode(), packed])
        self.socket.recv()

    def close(self) -> None:
        """Disconnect and stop the server."""
        self.socket.close(linger=0)
        self.process.terminate()
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.process.kill()

    def wait_forever(self) -> None:
        """Serve until Ctrl-C, SIGTERM (or the server exits), then close."""
        def stop(signum, frame):
            raise KeyboardInterrupt
        try:
            previous = signal.signal(signal.SIGTERM, stop)
        except ValueError:   # not the main thread: SIGTERM stays as it is
            previous = None
        try:
            while self.process.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
            self.close()

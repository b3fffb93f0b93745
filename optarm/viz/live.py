"""A live meshcat viewer: a server process bound to 127.0.0.1, fed over ZeroMQ."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from optarm.errors import InputError

if TYPE_CHECKING:
    pass

__all__ = ["LiveViewer", "viewer_js"]

def viewer_js() -> str:
    """Meshcat's viewer (JavaScript), to inline in pages."""
    import meshcat

    return (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text()


class LiveViewer:
    """A meshcat server process bound to 127.0.0.1, and a ZeroMQ connection to it."""

    def __init__(self, port: int | None = None):
        import zmq

        args = [sys.executable, "-m", "optarm._meshcat_server"]
        if port is not None:
            args += ["--port", str(port)]
        self.process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                        text=True)
        line = self.process.stdout.readline().split()
        if len(line) != 2:
            self.process.kill()
            raise InputError("The meshcat server did not start: "
                             + self.process.stderr.read().strip()[-500:])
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
        """Serve until Ctrl-C (or the server exits), then close."""
        try:
            while self.process.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            self.close()

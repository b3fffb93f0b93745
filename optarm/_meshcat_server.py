"""meshcat's server, bound to 127.0.0.1 only (its own web server listens on every interface).

Run as ``python -m optarm._meshcat_server [--port N] [--parent PID]``; prints "ZMQ_URL WEB_URL"
on one line, or one line starting with "error:" on stderr and exits 2 when the port cannot be
bound. With ``--parent``, it stops when that process is gone (a viewer killed by any signal
leaves no server behind).
"""

from __future__ import annotations

import argparse
import os
import sys

LOOPBACK = "127.0.0.1"
PARENT_POLL_MS = 500


def main() -> None:
    import tornado.ioloop
    import tornado.web
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LoopbackApplication(tornado.web.Application):
        def listen(self, port, address=LOOPBACK, **kwargs):
            return super().listen(port, address=LOOPBACK, **kwargs)

    class LoopbackBridge(ZMQWebSocketBridge):
        def make_app(self):
            app = super().make_app()
            app.__class__ = LoopbackApplication
            return app

    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, default=None)
    parser.add_argument("--parent", type=int, default=None)
    args = parser.parse_args()
    try:
        bridge = LoopbackBridge(host=LOOPBACK, port=args.port)
    except OSError as error:
        print(f"error: cannot listen on {LOOPBACK}:{args.port}: {error.strerror or error}",
              file=sys.stderr, flush=True)
        sys.exit(2)
    if args.parent is not None:
        def watch() -> None:
            if os.getppid() != args.parent:   # the parent is gone (re-parented to init)
                tornado.ioloop.IOLoop.current().stop()   # bridge.run() returns: exit
        tornado.ioloop.PeriodicCallback(watch, PARENT_POLL_MS).start()
    print(bridge.zmq_url, bridge.web_url, flush=True)
    sys.stdout.flush()
    bridge.run()


if __name__ == "__main__":
    main()

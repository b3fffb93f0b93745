"""meshcat's server, bound to 127.0.0.1 only (its own web server listens on every interface).

Run as ``python -m optarm._meshcat_server [--port N]``; prints "ZMQ_URL WEB_URL" on one line.
"""

from __future__ import annotations

import argparse
import sys

LOOPBACK = "127.0.0.1"


def main() -> None:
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
    args = parser.parse_args()
    bridge = LoopbackBridge(host=LOOPBACK, port=args.port)
    print(bridge.zmq_url, bridge.web_url, flush=True)
    sys.stdout.flush()
    bridge.run()


if __name__ == "__main__":
    main()

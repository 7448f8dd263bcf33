"""How far a robot can run ahead of a slow mapper: the bound of StreamFrames' buffering.

A mapper server in this process with its integration slowed to SLOW_S a frame; a client
streams a sequence folder's 640x480 frames as fast as the stream takes them. Counted: how many
frames the client's iterator had handed to gRPC beyond those acknowledged (the most at any
acknowledgement), and how many the server had read beyond the one it integrates.

    .venv/bin/python studies/mapper_flow_control.py SEQUENCE_FOLDER [FRAMES]
"""

from __future__ import annotations

import sys
import threading
import time

from fruitmap.clients.mapper_client import MapperClient, sequence_frames
from fruitmap.config import MapperSettings
from fruitmap.mapper import session as session_module
from fruitmap.mapper.server import build_mapper_server
from fruitmap.rpc.arrays import intrinsics_to_proto
from fruitmap.sequence import Sequence

SLOW_S = 0.1


def main() -> None:
    folder = sys.argv[1]
    frames_wanted = int(sys.argv[2]) if len(sys.argv) > 2 else 60
    counts = {"pulled": 0, "acked": 0, "decoded": 0, "integrated": 0}
    most = {"client_ahead": 0, "server_ahead": 0}
    lock = threading.Lock()

    integrate, decode = session_module.Session.integrate, session_module.Session.decode

    def slow_integrate(self, frame):
        time.sleep(SLOW_S)
        with lock:
            most["server_ahead"] = max(
                most["server_ahead"], counts["decoded"] - counts["integrated"] - 1
            )
            counts["integrated"] += 1
        return integrate(self, frame)

    def counted_decode(self, message):
        with lock:
            counts["decoded"] += 1
        return decode(self, message)

    session_module.Session.integrate = slow_integrate
    session_module.Session.decode = counted_decode
    server, _ = build_mapper_server(
        MapperSettings(host="127.0.0.1", port=0, completers=["none"], grace_s=1.0)
    )
    camera = Sequence(folder).camera
    source = sequence_frames(folder, requests=True)

    def frames(after):
        for index, request in enumerate(source(after)):
            if index >= frames_wanted:
                return
            counts["pulled"] += 1
            yield request

    def on_ack(_response):
        counts["acked"] += 1
        most["client_ahead"] = max(most["client_ahead"], counts["pulled"] - counts["acked"])

    try:
        with MapperClient(f"127.0.0.1:{server.port}") as client:
            client.create_session(
                session_id="flow",
                intrinsics=intrinsics_to_proto(camera.K, camera.width, camera.height),
                depth_scale=camera.depth_scale,
            )
            client.stream_frames("flow", frames, on_ack=on_ack)
    finally:
        server.stop(0)
    size = len(next(iter(source(None))).SerializeToString())
    print(
        f"{frames_wanted} frames of {size / 1e3:.0f} kB, mapper slowed to {SLOW_S * 1e3:.0f} ms "
        f"a frame: the client at most {most['client_ahead']} frames "
        f"({most['client_ahead'] * size / 1e6:.1f} MB) ahead of the acknowledgements; the "
        f"server at most {most['server_ahead']} read beyond the one integrating"
    )


if __name__ == "__main__":
    main()

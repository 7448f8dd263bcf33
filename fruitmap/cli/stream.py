"""`fruitmap stream`: send a sequence folder to a mapper server as a robot would.

Creates the session (or continues one with --session), streams every frame at the recorded
rate or as fast as the mapper takes them, resumes after a broken connection from the last frame
the mapper integrated, and with --close freezes the session's fruits and waits for their
completion. Prints a line per rejected frame and a summary.
"""

from __future__ import annotations

import argparse
import time


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "stream", help="stream a sequence folder to a mapper server", description=__doc__
    )
    parser.add_argument("--dataset", required=True, help="sequence folder (docs/sequences.md)")
    parser.add_argument("--server", required=True, help="mapper HOST:PORT")
    parser.add_argument("--session", default="", help="session id (default: a new one)")
    parser.add_argument("--robot-id", default="", help="robot id of a new session")
    parser.add_argument(
        "--rate", default="max", help="'recorded' (the sequence's timestamps), 'max', or Hz"
    )
    parser.add_argument(
        "--map-param", action="append", default=[], metavar="NAME=VALUE",
        help="a map setting of a new session (docs/mapper.md); repeatable",
    )  # fmt: skip
    parser.add_argument("--close", action="store_true", help="close the session at the end")
    from fruitmap.cli.client_options import add_client_security_arguments

    add_client_security_arguments(parser, server="--server")
    parser.set_defaults(func=run)


def _rate_hz(rate: str, sequence) -> float | None:
    from fruitmap.errors import InvalidArgumentError

    if rate == "max":
        return None
    if rate == "recorded":
        span = float(sequence.timestamps[-1] - sequence.timestamps[0]) if len(sequence) > 1 else 0
        return (len(sequence) - 1) / span if span > 0 else None
    try:
        hz = float(rate)
    except ValueError:
        hz = -1.0
    if not hz > 0:
        raise InvalidArgumentError(
            f"--rate {rate!r}: 'recorded', 'max' or a positive number of Hz", reason="BAD_ARG"
        )
    return hz


def stream_sequence(
    dataset: str, server: str, *, session_id: str = "", robot_id: str = "", rate: str = "max",
    map_params: dict | None = None, close: bool = False, progress: bool = True, security=None,
):  # fmt: skip
    """Streams `dataset` into a session of the mapper at `server` (reached with `security`, a
    ClientSecurity); returns (session id, StreamSummary, seconds)."""
    from fruitmap.clients.mapper_client import MapperClient, sequence_frames
    from fruitmap.errors import NotFoundError
    from fruitmap.rpc.arrays import intrinsics_to_proto
    from fruitmap.sequence import Sequence

    sequence = Sequence(dataset)
    camera = sequence.camera
    with MapperClient(server, security=security) as client:
        try:
            if not session_id:
                raise NotFoundError("new session")
            client.get_session(session_id)
        except NotFoundError:
            session_id = client.create_session(
                session_id=session_id,
                robot_id=robot_id,
                intrinsics=intrinsics_to_proto(camera.K, camera.width, camera.height),
                depth_scale=camera.depth_scale,
                map_settings=map_params,
            ).session_id
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(sequence), desc=f"streaming {session_id}", unit="frame")
        start = time.perf_counter()
        summary = client.stream_frames(
            session_id,
            sequence_frames(dataset, rate_hz=_rate_hz(rate, sequence), requests=True),
            on_ack=(lambda _: bar.update(1)) if bar is not None else None,
        )
        seconds = time.perf_counter() - start
        if bar is not None:
            bar.close()
        if close:
            client.close_session(session_id, wait_for_completion=True)
    return session_id, summary, seconds


def run(args: argparse.Namespace) -> int:
    from fruitmap.cli.client_options import client_security_from_args
    from fruitmap.mapper.settings import parse_map_params

    session_id, summary, seconds = stream_sequence(
        args.dataset,
        args.server,
        session_id=args.session,
        robot_id=args.robot_id,
        rate=args.rate,
        map_params=parse_map_params(args.map_param),
        close=args.close,
        security=client_security_from_args(args),
    )
    for index, reason, message in summary.rejections:
        print(f"frame {index} rejected [{reason}]: {message}")
    print(
        f"session {session_id}: {summary.integrated} frames integrated, {summary.rejected} "
        f"rejected, {summary.duplicates} duplicates, {summary.reconnects} reconnects in "
        f"{seconds:.1f} s ({summary.integrated / max(seconds, 1e-9):.1f} fps)"
        + ("; closed, every fruit completed" if args.close else "")
    )
    return 0

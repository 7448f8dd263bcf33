"""PoseSpread (fruitmap.completer.pose_spread) <-> the PoseSpread message of common.proto."""

from __future__ import annotations

from fruitmap.completer.pose_spread import PoseSpread
from fruitmap.v1 import common_pb2


def pose_spread_to_proto(spread: PoseSpread) -> common_pb2.PoseSpread:
    return common_pb2.PoseSpread(
        axis_spread_deg=float(spread.axis_spread_deg),
        centre_spread_m=float(spread.centre_spread_m),
        fits=int(spread.fits),
        axis_determined=bool(spread.axis_determined),
    )


def pose_spread_from_proto(message: common_pb2.PoseSpread) -> PoseSpread:
    return PoseSpread(
        axis_spread_deg=message.axis_spread_deg,
        centre_spread_m=message.centre_spread_m,
        fits=message.fits,
        axis_determined=message.axis_determined,
    )

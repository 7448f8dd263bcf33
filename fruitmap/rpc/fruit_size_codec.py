"""FruitSize (fruitmap.geometry.fruit_size) <-> the FruitSize message of common.proto."""

from __future__ import annotations

from fruitmap.geometry.fruit_size import DiameterRange, FruitSize
from fruitmap.v1 import common_pb2


def size_to_proto(size: FruitSize) -> common_pb2.FruitSize:
    message = common_pb2.FruitSize(
        height_m=float(size.height_m),
        equatorial_diameter_m=float(size.equatorial_diameter_m),
        volume_m3=float(size.volume_m3),
        volume_watertight=bool(size.volume_watertight),
    )
    if size.mass_kg is not None:
        message.mass_kg = float(size.mass_kg)
    spread = size.diameter_range
    if spread is not None:
        message.diameter_range_m.CopyFrom(
            common_pb2.DiameterRange(min=spread.min_m, max=spread.max_m, fits=spread.fits)
        )
    return message


def size_from_proto(message: common_pb2.FruitSize) -> FruitSize:
    spread = message.diameter_range_m
    return FruitSize(
        height_m=message.height_m,
        equatorial_diameter_m=message.equatorial_diameter_m,
        volume_m3=message.volume_m3,
        volume_watertight=message.volume_watertight,
        mass_kg=message.mass_kg if message.HasField("mass_kg") else None,
        diameter_range=DiameterRange(spread.min, spread.max, spread.fits)
        if message.HasField("diameter_range_m")
        else None,
    )

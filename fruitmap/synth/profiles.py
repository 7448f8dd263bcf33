"""Row profiles: the numbers that make a sweet-pepper row or a strawberry table-top look like one.

Lengths in metres, colours linear RGB in [0, 1]. World frame: the row runs along +x, the plants
stand at y = 0, the robot's aisle is at y < 0, the next row (background) at y > 0, z is up.

Sweet pepper: high-wire crop on a hanging gutter with rockwool slabs, two V-trained stems per
plant, nodes every 4-7.5 cm with one or two leaves (9-17 cm) and sometimes a fruit hanging on a
short, thick pedicel; the camera drives 0.40-0.60 m from the fruits. Strawberry: table-top
gutter at about 1 m, crowns on top, leaves above, fruits hanging below it on long trusses over
the aisle-side edge, some leaves draping down among them; the camera works closer
(0.32-0.45 m from the fruits) and looks up a little.
"""

from __future__ import annotations

from dataclasses import dataclass

from fruitmap.errors import look_up


@dataclass(frozen=True)
class RowProfile:
    species: str
    # Plants along the row and their stems.
    plant_spacing_m: float
    stems_per_plant: int
    stem_radius_m: float
    stem_lean_deg: float
    stem_top_m: float
    # Leaves: nodes along each stem, leaf blade length range, width / length, petiole length.
    node_spacing_m: tuple[float, float]
    leaf_length_m: tuple[float, float]
    leaf_width_ratio: tuple[float, float]
    petiole_length_m: tuple[float, float]
    leaflets: int  # 1 = simple leaf (pepper), 3 = trifoliate (strawberry)
    leaf_band_m: tuple[float, float]  # heights with leaves (above: out of the camera's view)
    next_row_leaf_top_m: float  # the next row is farther away, so more of it is in view
    # Fruits: height band of the fruit centres, distance of the fruit from the stem / gutter edge.
    fruit_band_m: tuple[float, float]
    pedicel_length_m: tuple[float, float]
    pedicel_radius_m: float
    # Background structures.
    gutter_top_m: float
    gutter_depth_m: float
    gutter_half_width_m: float
    next_row_y_m: float
    # Camera: distance from the plane where the fruits hang (y = fruit_plane_y_m), height,
    # pitch (+ = up), speed along the row.
    fruit_plane_y_m: float
    camera_distance_m: tuple[float, float]
    camera_height_m: float
    camera_pitch_deg: float
    speed_m_s: tuple[float, float]
    # Colours.
    leaf_colour: tuple[float, float, float]
    stem_colour: tuple[float, float, float]
    ripe_colours: tuple[tuple[float, float, float], ...]
    unripe_colour: tuple[float, float, float]
    ripe_fraction: float


SWEET_PEPPER_ROW = RowProfile(
    species="sweet_pepper",
    plant_spacing_m=0.30,
    stems_per_plant=2,
    stem_radius_m=0.0055,
    stem_lean_deg=7.0,
    stem_top_m=1.9,
    node_spacing_m=(0.04, 0.075),
    leaf_length_m=(0.09, 0.17),
    leaf_width_ratio=(0.5, 0.68),
    petiole_length_m=(0.025, 0.06),
    leaflets=1,
    leaf_band_m=(0.45, 1.45),
    next_row_leaf_top_m=1.8,
    fruit_band_m=(0.64, 0.96),
    pedicel_length_m=(0.02, 0.045),
    pedicel_radius_m=0.0045,
    gutter_top_m=0.42,
    gutter_depth_m=0.12,
    gutter_half_width_m=0.12,
    next_row_y_m=1.6,
    fruit_plane_y_m=-0.05,
    camera_distance_m=(0.40, 0.60),
    camera_height_m=0.82,
    camera_pitch_deg=-1.0,
    speed_m_s=(0.1, 0.3),
    leaf_colour=(0.10, 0.27, 0.06),
    stem_colour=(0.22, 0.42, 0.12),
    ripe_colours=((0.62, 0.04, 0.03), (0.86, 0.62, 0.04), (0.88, 0.33, 0.03)),
    unripe_colour=(0.10, 0.30, 0.05),
    ripe_fraction=0.7,
)

STRAWBERRY_ROW = RowProfile(
    species="strawberry",
    plant_spacing_m=0.18,
    stems_per_plant=1,
    stem_radius_m=0.0025,
    stem_lean_deg=0.0,
    stem_top_m=1.3,
    node_spacing_m=(0.0, 0.0),
    leaf_length_m=(0.045, 0.08),
    leaf_width_ratio=(0.6, 0.8),
    petiole_length_m=(0.10, 0.22),
    leaflets=3,
    leaf_band_m=(1.0, 1.3),
    next_row_leaf_top_m=1.3,
    fruit_band_m=(0.74, 0.88),
    pedicel_length_m=(0.03, 0.08),
    pedicel_radius_m=0.0012,
    gutter_top_m=1.05,
    gutter_depth_m=0.15,
    gutter_half_width_m=0.11,
    next_row_y_m=1.3,
    fruit_plane_y_m=-0.15,
    camera_distance_m=(0.32, 0.45),
    camera_height_m=0.83,
    camera_pitch_deg=6.0,
    speed_m_s=(0.1, 0.3),
    leaf_colour=(0.09, 0.28, 0.07),
    stem_colour=(0.25, 0.45, 0.15),
    ripe_colours=((0.72, 0.04, 0.06),),
    unripe_colour=(0.70, 0.78, 0.55),
    ripe_fraction=0.75,
)

ROW_PROFILES = {profile.species: profile for profile in (SWEET_PEPPER_ROW, STRAWBERRY_ROW)}


def row_profile(species: str) -> RowProfile:
    """The row profile of `species`; NotFoundError names the species synth can grow."""
    message = f"no synthetic row for species {species!r}; known"
    return look_up(ROW_PROFILES, species, message, reason="UNKNOWN_SPECIES")

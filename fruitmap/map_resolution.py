"""Voxel size of a fruit's submap in the panoptic map (design brief Sec. 3: 3 mm).

The completer's point clean-up and its defaults were tuned at this density, the benchmark's
"mapper-like" points are averaged at it, and the mapper's fruit submaps use it.
"""

FRUIT_VOXEL_M = 0.003

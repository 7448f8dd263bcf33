"""The mapper's volumetric layer: TSDF volumes for the background and the fruit submaps."""

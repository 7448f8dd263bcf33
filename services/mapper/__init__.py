"""The mapper service: sessions, panoptic map, tracking (import as fruitmap.mapper)."""

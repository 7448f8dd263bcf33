"""The mapper's data association: which segmenter label of a frame is which fruit submap."""

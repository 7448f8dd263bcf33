"""fruitmap: panoptic fruit mapping with shape completion and 7-DoF pose estimation."""

__version__ = "0.1.0"
API_VERSION = "fruitmap.v1"

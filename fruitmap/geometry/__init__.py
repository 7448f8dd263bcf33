"""fruitmap.geometry."""

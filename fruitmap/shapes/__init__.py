"""fruitmap.shapes."""

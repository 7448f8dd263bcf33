"""fruitmap.cli."""

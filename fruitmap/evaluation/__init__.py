"""fruitmap.evaluation."""

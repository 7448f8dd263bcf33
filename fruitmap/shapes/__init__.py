"""fruitmap.shapes: procedural fruit shapes and import of real scans, in the object frame."""

from fruitmap.shapes.procedural import generate_fruit
from fruitmap.shapes.strawberry import generate_strawberry
from fruitmap.shapes.sweet_pepper import generate_sweet_pepper

__all__ = ["generate_fruit", "generate_strawberry", "generate_sweet_pepper"]

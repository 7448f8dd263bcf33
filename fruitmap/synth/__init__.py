"""fruitmap.synth."""

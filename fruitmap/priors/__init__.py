"""fruitmap.priors."""

"""fruitmap.rpc."""

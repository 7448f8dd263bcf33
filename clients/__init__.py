"""Python clients of the fruitmap services (import as fruitmap.clients)."""

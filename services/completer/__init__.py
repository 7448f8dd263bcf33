"""The completer service: joint shape and Sim(3) pose fitting (import as fruitmap.completer)."""

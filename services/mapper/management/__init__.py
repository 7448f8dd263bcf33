"""Map management: the submaps' lifecycle and the hand-off of frozen fruits to completers."""

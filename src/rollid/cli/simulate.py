"""`rollid simulate` (to be written)."""

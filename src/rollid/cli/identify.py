"""`rollid identify` (to be written)."""

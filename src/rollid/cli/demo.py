"""`rollid demo` (to be written)."""

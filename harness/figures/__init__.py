"""Plotting helpers: figures drawn from scenario results (they read numbers, they never solve)."""

"""Research tooling: experiment grids, run records, statistics and the results report.

Nothing in the runtime packages imports this package; it imports them.
"""

"""Offline analysis of the DP system's loops: closed-loop matrices, stability at a frozen rate of
turn, H∞/H2 norms (docs/theory/controller.md §5)."""

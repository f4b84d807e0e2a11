"""Environment: current, wind and waves (Lindegaard 2003, Sec. 2.5; docs/theory/vessel-and-environment.md §3)."""

"""Environment: current, wind and waves (vessel-environment.md §2)."""

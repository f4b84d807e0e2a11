"""Process-plant models beyond the 3-DOF low-frequency vessel (docs/unified-model.md)."""

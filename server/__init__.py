"""The DP console server: FastAPI + websockets + viser over sim/ (see docs/architecture.md)."""

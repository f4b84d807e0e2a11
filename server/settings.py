"""The server's configuration: one pydantic-settings model, read from (highest first) the command line
of `python -m server`, environment variables, and the defaults here.

    python -m server --port 8010 --no-viser          # flags: the field names in kebab case
    DP_MAX_SESSIONS=20 PORT=8010 python -m server     # environment: DP_<FIELD>; PORT and VISER_PORT as well

PORT and VISER_PORT are read without the prefix because the Dockerfile and most hosting platforms
set them that way. Every value is range-checked; a bad one is a one-line error naming it.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

from pydantic import AliasChoices, Field, field_validator
from pydantic_settings import BaseSettings, CliImplicitFlag, CliSuppress, SettingsConfigDict

from sim.config import scenario_names

ROOT = Path(__file__).resolve().parent.parent
Hdri = Literal["apartment", "city", "dawn", "forest", "lobby", "night", "park", "studio", "sunset", "warehouse"]


class Settings(BaseSettings):
    model_config = SettingsConfigDict(
        env_prefix="DP_", cli_prog_name="python -m server", cli_kebab_case=True, cli_implicit_flags=True,
        cli_hide_none_type=True, cli_avoid_json=True, populate_by_name=True, extra="forbid")

    host: str = Field("127.0.0.1", description="address to listen on (0.0.0.0: all interfaces)")
    port: int = Field(8000, ge=0, le=65535, validation_alias=AliasChoices("port", "PORT"),
                      description="HTTP port of the console and API (0 = any free port)")
    scenario: str = Field("training", description="default scenario of a new session")
    viser: CliImplicitFlag[bool] = Field(True, description="start the 3D view (--no-viser: do not)")
    viser_port: int = Field(8080, ge=0, le=65535, validation_alias=AliasChoices("viser_port", "VISER_PORT"),
                            description="port of the 3D view (viser moves to the next free one if busy; 0 = any)")
    hdri: Hdri | None = Field(None, description="viser environment map (off by default: it stalls software "
                                                "WebGL for seconds)")
    max_sessions: int = Field(100, ge=1, le=100_000, description="session limit (429 beyond it)")
    workers: int = Field(min(2, os.cpu_count() or 1), ge=1, le=64,
                         description="session worker processes (default: the cores, at most 2)")
    allow_origin: list[str] = Field([], description="extra websocket Origin to accept (repeatable); by default "
                                                    "only the same host")
    idle_timeout: float = Field(1800.0, ge=0.0, description="remove a session after this many seconds without "
                                                            "clients or commands (0 = never)")
    presets_file: Path | None = Field(None, description="keep saved gain presets in this JSON file")
    log_level: Literal["debug", "info", "warning", "error"] = Field("info", description="log level")
    # For tests and debugging, not in --help: sessions in threads of this process, no DP system.
    worker_mode: CliSuppress[Literal["process", "thread"]] = "process"
    dp: CliSuppress[bool] = True
    web_dir: CliSuppress[Path] = ROOT / "web"

    @field_validator("scenario")
    @classmethod
    def _known_scenario(cls, name: str) -> str:
        if name not in scenario_names():
            raise ValueError(f"unknown scenario {name!r} (allowed: {', '.join(scenario_names())})")
        return name

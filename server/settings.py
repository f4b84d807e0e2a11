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

from pydantic import AliasChoices, Field, model_validator
from pydantic_settings import BaseSettings, CliImplicitFlag, CliSuppress, SettingsConfigDict

from sim.config import scenario_names, use_config_dir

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
    allow_origin: list[str] = Field([], description="extra Origin to accept on websockets and REST writes "
                                                    "(repeatable; * = any); by default only the same host")
    allow_host: list[str] = Field([], description="extra Host name to serve (repeatable; * = any); by default "
                                                  "only loopback names and --host (stops DNS rebinding)")
    instructor_token: str | None = Field(None, min_length=16, max_length=256,
                                         description="a token that steers every session and writes every preset "
                                                     "(X-Control-Token); none by default")
    idle_timeout: float = Field(1800.0, ge=0.0, description="remove a session after this many seconds without "
                                                            "clients or commands (0 = never)")
    config_dir: Path | None = Field(None, description="take vessels/ and scenarios/ from this directory instead "
                                                      "of config/")
    presets_file: Path | None = Field(None, description="keep saved gain presets in this JSON file (default: in the "
                                                        "recording database)")
    data_dir: Path = Field(Path("data"), description="directory of the recording database (recordings.db, SQLite "
                                                     "in WAL mode): sessions, commands, checkpoints, presets")
    database_url: str | None = Field(None, max_length=2000,
                                     description="record into this database instead (SQLAlchemy URL, e.g. "
                                                 "postgresql+psycopg://user@host/db)")
    max_import: int = Field(64 * 1024 * 1024, ge=1024, le=1 << 30,
                            description="largest recording file POST /api/recordings/import takes [bytes] (413 beyond)")
    record: CliImplicitFlag[bool] = Field(True, description="record every session (--no-record: do not)")
    max_presets: int = Field(100, ge=0, le=10_000, description="most user presets kept (409 beyond)")
    max_body: int = Field(64 * 1024, ge=1024, le=16 * 1024 * 1024,
                          description="largest REST request body [bytes] (413 beyond)")
    ws_rate: float = Field(30.0, ge=1.0, le=100_000.0, description="websocket messages per second a client may send "
                                                                "(sustained; excess ones get an error reply)")
    ws_burst: int = Field(60, ge=1, le=100_000, description="websocket messages a client may send at once")
    command_rate: float = Field(100.0, ge=1.0, le=100_000.0, description="commands per second one session accepts, "
                                                                       "from all its clients (429 beyond)")
    log_level: Literal["debug", "info", "warning", "error"] = Field("info", description="log level")
    # For tests and debugging, not in --help: sessions in threads of this process, no DP system.
    worker_mode: CliSuppress[Literal["process", "thread"]] = "process"
    dp: CliSuppress[bool] = True
    web_dir: CliSuppress[Path] = ROOT / "web"

    @model_validator(mode="after")
    def _known_scenario(self) -> Settings:
        if self.config_dir is not None:
            if not (self.config_dir / "scenarios").is_dir():
                raise ValueError(f"config_dir: {self.config_dir} has no scenarios/ directory")
            use_config_dir(self.config_dir)
        if self.scenario not in scenario_names():
            raise ValueError(f"scenario: unknown scenario {self.scenario!r} (allowed: {', '.join(scenario_names())})")
        return self

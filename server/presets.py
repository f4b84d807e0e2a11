"""Named gain sets saved on the server (GET/POST /api/presets), optionally kept in a JSON file."""
from __future__ import annotations

import json
import logging
import math
import re
import threading
from pathlib import Path

from server.errors import CommandError
from sim.names import GAIN_GROUPS

log = logging.getLogger("server.presets")
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9 _.\-]{0,63}$")


def check_gain_set(gains: object, schema: dict | None) -> dict:
    """{group: {name: value}}: known groups, finite values, and the DP system's ranges when known."""
    if not isinstance(gains, dict) or not gains:
        raise CommandError(422, "gains: must be a non-empty object {group: {name: value}}")
    for group, values in gains.items():
        if group not in GAIN_GROUPS:
            raise CommandError(422, f"gains.{group}: unknown group (allowed: {', '.join(GAIN_GROUPS)})")
        if not isinstance(values, dict):
            raise CommandError(422, f"gains.{group}: must be an object {{name: value}}")
        props = (schema or {}).get(group, {}).get("properties") if schema else None
        for name, v in values.items():
            where = f"gains.{group}.{name}"
            if props is not None and name not in props:
                raise CommandError(422, f"{where}: unknown gain (allowed: {', '.join(props)})")
            if isinstance(v, bool):
                continue
            vals = v if isinstance(v, list) else [v]
            for x in vals:
                if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                    raise CommandError(422, f"{where}: must be a finite number, got {x!r}")
                p = (props or {}).get(name, {})
                lo, hi = p.get("minimum"), p.get("maximum")
                if (lo is not None and x < lo) or (hi is not None and x > hi):
                    unit = p.get("unit", "")
                    raise CommandError(422, f"{where}: {x:g} is outside the allowed range "
                                            f"[{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
                                            f"{' ' + unit if unit else ''}")
    return gains


class PresetStore:
    def __init__(self, path: Path | None = None):
        self.path = path
        self.lock = threading.Lock()
        self.presets: dict[str, dict] = {}
        if path is not None and path.exists():
            try:
                data = json.loads(path.read_text())
                self.presets = {p["name"]: p["gains"] for p in data}
            except (ValueError, KeyError, TypeError) as err:
                log.warning("ignoring the presets file %s: %s", path, err)

    def list(self) -> list[dict]:
        return [{"name": n, "gains": g} for n, g in sorted(self.presets.items())]

    def get(self, name: str) -> dict | None:
        return self.presets.get(name)

    def resolve(self, cmd: dict) -> dict:
        """A preset command naming a set saved here carries its values into the event log, so the
        log alone replays the run (the DP system's own presets are named only)."""
        if cmd["type"] == "preset" and cmd["name"] in self.presets:
            return {**cmd, "gains": self.presets[cmd["name"]]}
        return cmd

    def save(self, name: object, gains: object, schema: dict | None) -> dict:
        if not isinstance(name, str) or not NAME.match(name):
            raise CommandError(422, "name: 1-64 characters: letters, digits, space, _ . - (starting with a letter or "
                                    "digit)")
        check_gain_set(gains, schema)
        with self.lock:
            self.presets[name] = gains   # type: ignore[assignment]
            if self.path is not None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                tmp = self.path.with_suffix(".tmp")
                tmp.write_text(json.dumps(self.list(), indent=1))
                tmp.replace(self.path)
        return {"name": name, "gains": gains}

"""Named gain sets saved on the server (GET/POST/DELETE /api/presets), optionally kept in a JSON file.

Authority: the DP system's own presets (pid, low, high, ...) are read-only, and no user preset may take
their names. Writing a user preset needs a control token, of any running session or the instructor's;
the preset remembers a hash of that token, and only the same token (or the instructor's) may replace
or delete it. Limits: names of 1-64 characters, at most `max_presets` presets of at most
MAX_PRESET_BYTES each, so the store (and a GET of it) stays small.
"""
from __future__ import annotations

import hashlib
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
MAX_PRESET_BYTES = 8 * 1024         # serialised gains of one preset; the whole DP gain set is ~1 kB


def owner_of(token: str) -> str:
    """What a preset keeps of the token that wrote it: a hash, never the token."""
    return hashlib.sha256(token.encode()).hexdigest()


def check_gain_set(gains: object, schema: dict | None, ranges: bool = True, prefix: str = "gains.{group}.") -> dict:
    """{group: {name: value}}: known groups and gains, values of the type the DP system's schema gives
    (a number is never a boolean or a string), finite, and (ranges=True) within the schema's range."""
    if not isinstance(gains, dict) or not gains:
        raise CommandError(422, "gains: must be a non-empty object {group: {name: value}}")
    for group, values in gains.items():
        if group not in GAIN_GROUPS:
            raise CommandError(422, f"gains.{group}: unknown group (allowed: {', '.join(GAIN_GROUPS)})")
        if not isinstance(values, dict) or not values:
            raise CommandError(422, f"gains.{group}: must be a non-empty object {{name: value}}")
        props = (schema or {}).get(group, {}).get("properties") if schema else None
        for name, v in values.items():
            where = prefix.format(group=group) + name
            if props is not None and name not in props:
                raise CommandError(422, f"{where}: unknown gain (allowed: {', '.join(props)})")
            values[name] = _check_value(where, v, (props or {}).get(name), ranges)
    return gains


def _check_value(where: str, v: object, p: dict | None, ranges: bool) -> object:
    """The value, checked (and a whole float made an int where the schema asks for an integer)."""
    kind = (p or {}).get("type")
    enum = (p or {}).get("enum")
    if enum is not None:
        if isinstance(v, bool) != isinstance(enum[0], bool) or v not in enum:
            raise CommandError(422, f"{where}: must be one of {', '.join(map(str, enum))}, got {v!r}")
        return v
    if kind == "boolean" or (p is None and isinstance(v, bool)):
        if not isinstance(v, bool):
            raise CommandError(422, f"{where}: must be true or false, got {v!r}")
        return v
    if kind == "string" or (p is None and isinstance(v, str)):
        if not isinstance(v, str) or len(v) > 64:
            raise CommandError(422, f"{where}: must be a name (a string of at most 64 characters), got {v!r}")
        return v
    if kind == "integer" and isinstance(v, float) and v.is_integer():
        v = int(v)                        # JSON Schema's integer: 2.0 is one
    vals = v if isinstance(v, list) and kind in (None, "array") else [v]
    for x in vals:
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise CommandError(422, f"{where}: must be a finite number, got {x!r}")
        if kind == "integer" and not isinstance(x, int):
            raise CommandError(422, f"{where}: must be a whole number, got {x!r}")
        lo, hi = (p or {}).get("minimum"), (p or {}).get("maximum")
        if ranges and ((lo is not None and x < lo) or (hi is not None and x > hi)):
            unit = (p or {}).get("unit", "")
            raise CommandError(422, f"{where}: {x:g} is outside the allowed range "
                                    f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]"
                                    f"{' ' + unit if unit else ''}")
    return v


class PresetStore:
    def __init__(self, path: Path | None = None, max_presets: int = 100, db=None):
        self.path = path
        self.db = db if path is None else None     # the recording database (server/store.py), without a file
        self.max_presets = max_presets
        self.builtin: frozenset[str] = frozenset()     # the DP system's preset names, once a worker reports them
        self.lock = threading.Lock()
        self.presets: dict[str, dict] = {}             # name -> {"gains": {...}, "owner": sha256 of the token}
        if path is not None and path.exists():
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
                for p in data:
                    self.presets[p["name"]] = {"gains": check_gain_set(p["gains"], None), "owner": p.get("owner")}
            except (ValueError, KeyError, TypeError, CommandError) as err:
                log.warning("ignoring the presets file %s: %s", path, getattr(err, "message", err))
                self.presets = {}
        if self.db is not None:
            from server.store import presets as table
            with self.db.connect() as conn:
                for name, data in conn.execute(table.select().with_only_columns(table.c.name, table.c.data)):
                    try:
                        p = json.loads(data)
                        self.presets[name] = {"gains": check_gain_set(p["gains"], None), "owner": p.get("owner")}
                    except (ValueError, KeyError, TypeError, CommandError) as err:
                        log.warning("ignoring the stored preset %r: %s", name, getattr(err, "message", err))

    def page(self, offset: int = 0, limit: int = 100) -> tuple[list[dict], int]:
        names = sorted(self.presets)
        return [{"name": n, "gains": self.presets[n]["gains"]} for n in names[offset:offset + limit]], len(names)

    def names(self) -> list[str]:
        return sorted(self.presets)

    def resolve(self, cmd: dict) -> dict:
        """A preset command naming a set saved here carries its values into the event log, so the
        log alone replays the run (the DP system's own presets are named only)."""
        if cmd["type"] == "preset" and cmd["name"] not in self.builtin and cmd["name"] in self.presets:
            return {**cmd, "gains": self.presets[cmd["name"]]["gains"]}
        return cmd

    def _check_authority(self, name: str, owner: str, instructor: bool, verb: str) -> dict | None:
        if name in self.builtin:
            raise CommandError(409, f"name: {name!r} is a preset of the DP system, which is read-only (choose "
                                    "another name)")
        old = self.presets.get(name)
        if old is not None and not instructor and old.get("owner") != owner:
            raise CommandError(403, f"name: preset {name!r} was saved with another control token; only that "
                                    f"token or the instructor's may {verb} it")
        return old

    def save(self, name: str, gains: object, schema: dict | None, owner: str, instructor: bool = False) -> dict:
        if not isinstance(name, str) or not NAME.match(name):
            raise CommandError(422, "name: 1-64 characters: letters, digits, space, _ . - (starting with a letter or "
                                    "digit)")
        check_gain_set(gains, schema)
        size = len(json.dumps(gains, separators=(",", ":")))
        if size > MAX_PRESET_BYTES:
            raise CommandError(413, f"gains: {size} bytes is over the limit of {MAX_PRESET_BYTES} bytes per preset "
                                    f"(allowed range [1, {MAX_PRESET_BYTES}] bytes)")
        with self.lock:
            old = self._check_authority(name, owner, instructor, "replace")
            if old is None and len(self.presets) >= self.max_presets:
                raise CommandError(409, f"name: the server keeps at most {self.max_presets} presets; delete one "
                                        "first (DELETE /api/presets/{name})")
            self.presets[name] = {"gains": gains, "owner": old.get("owner") if old else owner}
            self._write()
        return {"name": name, "gains": gains}

    def delete(self, name: str, owner: str, instructor: bool = False) -> None:
        with self.lock:
            if name not in self.builtin and name not in self.presets:
                raise CommandError(404, f"name: no preset {name!r}")
            self._check_authority(name, owner, instructor, "delete")
            del self.presets[name]
            self._write()

    def _write(self) -> None:
        if self.db is not None:
            import time

            from server.store import presets as table
            with self.db.begin() as conn:          # the whole set in one transaction, as the file is replaced
                conn.execute(table.delete())
                if self.presets:
                    conn.execute(table.insert(), [{"name": n, "data": json.dumps(p), "updated_at": time.time()}
                                                  for n, p in sorted(self.presets.items())])
            return
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        rows = [{"name": n, **p} for n, p in sorted(self.presets.items())]
        tmp.write_text(json.dumps(rows, indent=1), encoding="utf-8")
        tmp.replace(self.path)

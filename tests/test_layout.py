"""The package layout: the documented entry points import from their old flat paths, docs/architecture.md's
module map names every module of sim/ and server/ and nothing that is not there, and the workers' code
never imports FastAPI."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAP = (ROOT / "docs" / "architecture.md").read_text()


def test_documented_entry_points_still_import():
    from sim.actuators import actuator_forces
    from sim.allocation import make_allocator
    from sim.config import load_vessel
    from sim.dp.allocation import make_allocator as new_make
    from sim.dp.modes import DPSystem as NewDP
    from sim.modes import DPSystem
    from sim.plant.actuators import actuator_forces as new_forces
    from sim.simulation import Simulation
    assert DPSystem is NewDP and make_allocator is new_make and actuator_forces is new_forces
    assert callable(load_vessel) and callable(Simulation)


def _modules(package: str) -> list[Path]:
    return sorted(p.relative_to(ROOT) for p in (ROOT / package).rglob("*.py")
                  if p.name != "__init__.py" and "__pycache__" not in p.parts)


SHIMS = {"sim/modes.py", "sim/actuators.py"}


def test_the_module_map_names_every_module():
    missing = []
    for rel in _modules("sim") + _modules("server"):
        s = rel.as_posix()
        if s in SHIMS or s.startswith("server/routes/"):
            continue
        # named by its path, or by its file name in its package's row
        row = next((ln for ln in MAP.splitlines() if ln.startswith("|") and f"`{rel.parent.as_posix()}/`" in ln), "")
        if f"`{s}`" not in MAP and f"`{rel.name}`" not in row:
            missing.append(s)
    assert not missing, f"docs/architecture.md does not name: {missing}"


def test_the_module_map_names_nothing_that_is_not_there():
    named = set(re.findall(r"`((?:sim|server)/[\w/]+(?:\.py|/))`", MAP))
    assert len(named) > 30
    gone = sorted(n for n in named if not (ROOT / n).exists())
    assert not gone, f"docs/architecture.md names what is not in the tree: {gone}"


def test_worker_code_does_not_import_fastapi():
    code = ("import sys, server.host, server.session, server.twin, sim.experiments.twin; "
            "print('fastapi' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"

"""Twin (A/B) sessions in the session worker; see docs/architecture.md "A/B twin sessions".

A twin is one session (one real-time clock, one event log) whose simulation is a sim.twin.TwinSimulation:
    POST /api/sessions {"scenario", "seed", "twin": {"a": {"allocation": "pinv"},
                                                    "b": {"allocation": "rudder", "alpha_max_deg": 32}}}
Its commands go through the same server.session.apply_command as any session's, to both runs. Its
state frames carry run A at the top level, run B under "b" and the comparison under "twin".
The routes are in server/routes/twin.py; this module runs in the worker (no web framework).
"""
from __future__ import annotations

from server.errors import CommandError


def new_twin(scenario: str, seed: int, twin: dict, use_dp: bool = True):
    """(TwinSimulation, its TwinDP, "") for server.session.Session; the twin needs the DP system."""
    from server.session import load_dp_class
    from sim.twin import TwinSimulation, parse_twin
    if not use_dp:
        raise CommandError(503, "twin: needs the DP system, which is switched off on this server (--no-dp)")
    cls, reason = load_dp_class()
    if cls is None:
        raise CommandError(503, f"twin: needs the DP system: {reason}")
    try:
        cfg = parse_twin(twin)
    except ValueError as err:
        raise CommandError(422, str(err)) from None
    try:
        sim = TwinSimulation(scenario, seed, cfg.a, cfg.b, dp_class=cls)
    except ValueError as err:
        if not str(err).startswith("twin:"):
            raise
        raise CommandError(409, str(err)) from None
    return sim, sim.dp, ""


def twin_log(session, every_s: float) -> dict:
    """The twin's log rows about every `every_s` seconds (raw numbers: formatting is the helper's)."""
    sim = session.sim
    if not hasattr(sim, "log"):
        raise CommandError(409, f"twin: session {session.id} is not a twin session (start one with \"twin\")")
    every = max(1, int(round(every_s / (sim.dt * sim.log.stride)))) if every_s > 0 else 1
    return {"data": sim.log.array(every), "froude": sim.froude, "runs": sim.run_config(), "t": sim.t,
            "thrusters": list(sim.thrusters), "mains": list(sim.mains),
            "scenario": sim.scenario.name, "seed": sim.seed}

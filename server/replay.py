"""Replay a session from its event log (GET /api/sessions/{id}/events, with its control token), bit for bit.

    python -m server.replay events.json --until 1500 --out snapshot.json

The first event names the scenario and seed; every simulation command is re-applied at the step
index it was applied at live (before that step runs). Real-time commands (pause, resume, step,
speed) only decided when steps ran, and the recorded ones (ack, control) changed nothing, so they are
skipped; an exercise's timeline comes from the head entry, not from the file. `start` and `run_to` are
also how a session worker restores the sessions of a failed one (server/host.py op_restore), from a
checkpoint or the seed.
"""
from __future__ import annotations

import argparse
import json
import sys

from server.commands import NOT_SIMULATION
from server.errors import CommandError
from server.session import apply_command, new_simulation
from sim.simulation import Simulation


class ReplayMismatch(AssertionError):
    """A command's outcome in the replay differs from the log (the log is not from this code)."""


def start(head: dict):
    """(sim, dp or None, reason) of a logged session's head entry {type: session, scenario, seed, dp, twin?}."""
    if head.get("type") != "session":
        raise ValueError("events: the first event must be the session's creation {type: session, scenario, seed}")
    if head.get("twin") is not None:      # an A/B twin session (server/twin.py)
        from server.twin import new_twin
        sim, dp, reason = new_twin(head["scenario"], head["seed"], head["twin"], head.get("dp", True))
        if head.get("exercise") is not None:
            from sim.exercise import Exercise
            Exercise.model_validate(head["exercise"]).schedule_into(sim)
    else:
        sim, dp, reason = new_simulation(head["scenario"], head["seed"], use_dp=head.get("dp", True),
                                         exercise=head.get("exercise"))
    if head.get("dp", True) and dp is None:
        raise ValueError(f"events: the log was made with the DP system, which is not available: {reason}")
    return sim, dp, reason


def run_to(sim: Simulation, dp, reason: str, events: list[dict], until_step: int, tick=None) -> Simulation:
    """Apply the logged simulation commands at their step indices while stepping to `until_step`.
    tick(): called every 100 steps (a worker's heartbeat while it restores a session)."""
    cmds = [e for e in events if e["command"]["type"] not in NOT_SIMULATION | {"error", "session"}]
    i = 0
    while True:
        while i < len(cmds) and cmds[i]["step"] <= sim.step_count:
            e = cmds[i]
            if e["step"] < sim.step_count:
                raise ValueError(f"events: step indices must not decrease (event {i + 1} at step {e['step']}, "
                                 f"the simulation is at step {sim.step_count})")
            try:
                apply_command(sim, dp, e["command"], reason)
                ok = True
            except CommandError:
                ok = False
            if ok != e["result"].get("ok", True):
                raise ReplayMismatch(f"event at step {e['step']} ({e['command']['type']}): "
                                     f"{'accepted' if ok else 'refused'} in the replay, not in the log")
            i += 1
        if sim.step_count >= until_step:
            return sim
        sim.step()
        if tick is not None and sim.step_count % 100 == 0:
            tick()


def replay(events: list[dict], until_step: int | None = None) -> Simulation:
    """Re-run the logged session up to `until_step` (default: the last logged command's step)."""
    sim, dp, reason = start(events[0]["command"])
    if until_step is None:
        until_step = max([e["step"] for e in events[1:] if e["command"]["type"] not in NOT_SIMULATION],
                         default=0)
    return run_to(sim, dp, reason, events[1:], until_step)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m server.replay", description=__doc__.split("\n\n")[0])
    p.add_argument("events", help="event log JSON file (GET /api/sessions/{id}/events), - for stdin")
    p.add_argument("--until", type=int, default=None, help="step index to stop at")
    p.add_argument("--out", default="-", help="write the final snapshot here (default stdout)")
    a = p.parse_args(argv)
    events = json.load(sys.stdin if a.events == "-" else open(a.events))
    snap = replay(events, a.until).snapshot()
    text = json.dumps(snap, indent=1)
    if a.out == "-":
        print(text)
    else:
        with open(a.out, "w") as fh:
            fh.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

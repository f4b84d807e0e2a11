"""GET /metrics: Prometheus text exposition format (version 0.0.4), written by hand (no extra package)."""
from __future__ import annotations

import time

from server.host import LATENESS_BUCKETS


def _esc(v: str) -> str:
    return str(v).replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def _labels(d: dict) -> str:
    return "{" + ",".join(f'{k}="{_esc(v)}"' for k, v in d.items()) + "}" if d else ""


class _Out:
    def __init__(self):
        self.lines: list[str] = []

    def metric(self, name: str, kind: str, help_: str, samples: list[tuple[dict, float]]) -> None:
        self.lines.append(f"# HELP {name} {help_}")
        self.lines.append(f"# TYPE {name} {kind}")
        for labels, value in samples:
            self.lines.append(f"{name}{_labels(labels)} {_num(value)}")


def _num(v: float) -> str:
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def render(engine, viewer=None) -> str:
    o = _Out()
    sessions = engine.sessions
    stats = [w.stats for w in engine.workers if w.stats]
    o.metric("dp_sessions", "gauge", "Sessions running now.", [({}, len(sessions))])
    o.metric("dp_session_limit", "gauge", "Most sessions the server accepts (429 beyond).", [({}, engine.max_sessions)])
    o.metric("dp_sessions_created_total", "counter", "Sessions created since start.",
             [({}, engine.counters["sessions_created"])])
    o.metric("dp_workers_alive", "gauge", "Session worker processes running.",
             [({}, sum(1 for w in engine.workers if w.alive))])
    o.metric("dp_steps_total", "counter", "Physics steps taken, all sessions.", [({}, sum(s["steps"] for s in stats))])
    steps = {}
    for s in stats:
        steps.update(s.get("session_steps", {}))
    o.metric("dp_session_steps", "gauge", "Step index of each session.",
             [({"session": sid}, steps[sid]) for sid in sessions if sid in steps])
    o.metric("dp_step_overruns_total", "counter",
             "Times a session fell more than 1 s behind real time and was re-anchored.",
             [({}, sum(s["overruns"] for s in stats))])
    buckets, lat_sum, lat_n, lat_max = engine.lateness()
    o.lines.append("# HELP dp_step_lateness_seconds Wall-clock time a physics step finished after it was due.")
    o.lines.append("# TYPE dp_step_lateness_seconds histogram")
    cum = 0
    for le, n in zip(list(LATENESS_BUCKETS) + ["+Inf"], buckets):
        cum += n
        o.lines.append(f'dp_step_lateness_seconds_bucket{{le="{le}"}} {cum}')
    o.lines.append(f"dp_step_lateness_seconds_sum {_num(lat_sum)}")
    o.lines.append(f"dp_step_lateness_seconds_count {lat_n}")
    o.metric("dp_step_lateness_max_seconds", "gauge", "Largest step lateness in the last second.", [({}, lat_max)])

    clients = [(rec, c) for rec in sessions.values() for c in rec.clients.values()]
    o.metric("dp_clients", "gauge", "Websocket clients streaming now.", [({}, len(clients))])
    o.metric("dp_client_frames_sent_total", "counter", "State frames sent to each connected client.",
             [({"session": rec.id, "client": str(c.id)}, c.sent) for rec, c in clients])
    o.metric("dp_client_frames_dropped_total", "counter",
             "State frames dropped for each connected client because it had not taken the previous one.",
             [({"session": rec.id, "client": str(c.id)}, c.dropped) for rec, c in clients])
    sent = sum(r.frames_sent for r in sessions.values()) + sum(c.sent for _, c in clients) + engine.counters["frames_sent"]
    dropped = (sum(r.frames_dropped for r in sessions.values()) + sum(c.dropped for _, c in clients)
               + engine.counters["frames_dropped"])
    o.metric("dp_frames_sent_total", "counter", "State frames sent, all clients ever.", [({}, sent)])
    o.metric("dp_frames_dropped_total", "counter", "State frames dropped, all clients ever.", [({}, dropped)])
    o.metric("dp_commands_total", "counter", "Commands received, by type.",
             [({"type": k}, v) for k, v in sorted(engine.counters["commands"].items())])
    o.metric("dp_command_errors_total", "counter", "Commands refused.", [({}, engine.counters["command_errors"])])
    cpu = [({"process": "web"}, time.process_time())]
    cpu += [({"process": f"worker{s['index']}"}, s["cpu"]) for s in stats if engine.mode == "process"]
    o.metric("dp_process_cpu_seconds_total", "counter", "CPU time used (user + system) by each server process.", cpu)
    if viewer is not None:
        o.metric("dp_viser_clients", "gauge", "Browsers connected to the 3D view.", [({}, viewer.client_count())])
        o.metric("dp_viser_updates_total", "counter", "Pose updates sent to the 3D view.", [({}, viewer.updates)])
    return "\n".join(o.lines) + "\n"

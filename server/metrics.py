"""GET /metrics with prometheus-client: a collector that reads the engine (and the 3D view) when
scraped. Most numbers live in the session workers and arrive once a second in their stats, so they
are gathered at scrape time rather than kept in the client library's own counters; one registry per
app, so several apps in one process (tests) do not clash.
"""
from __future__ import annotations

import time
from collections.abc import Iterator

from prometheus_client import CONTENT_TYPE_LATEST, CollectorRegistry, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily, Metric
from prometheus_client.registry import Collector

from server.host import LATENESS_BUCKETS


class EngineCollector(Collector):
    def __init__(self, engine, viewer=lambda: None):
        self.engine = engine
        self.viewer = viewer            # a callable: the 3D view starts after the app is built

    def collect(self) -> Iterator[Metric]:
        e = self.engine
        sessions = e.sessions
        stats = [w.stats for w in e.workers if w.stats]
        yield _gauge("dp_sessions", "Sessions running now.", len(sessions))
        yield _gauge("dp_session_limit", "Most sessions the server accepts (429 beyond).", e.max_sessions)
        yield _counter("dp_sessions_created", "Sessions created since start.", e.counters["sessions_created"])
        yield _gauge("dp_workers_alive", "Session worker processes running.", sum(1 for w in e.workers if w.alive))
        yield _counter("dp_worker_failures", "Session workers found hung or dead, killed and replaced.",
                       e.counters["worker_failures"])
        yield _counter("dp_sessions_recovered", "Sessions restored on a new worker after a worker failure.",
                       e.counters["sessions_recovered"])
        yield _counter("dp_sessions_lost", "Sessions that could not be restored after a worker failure.",
                       e.counters["sessions_lost"])
        yield _gauge("dp_event_log_entries", "Event-log entries kept in memory, all sessions.",
                     sum(len(r.log) for r in sessions.values()))
        yield _gauge("dp_event_log_bytes", "Bytes of the event-log entries kept in memory (as JSON), all sessions.",
                     sum(r.log_bytes for r in sessions.values()))
        yield _gauge("dp_checkpoint_bytes", "Bytes of the sessions' latest checkpoints kept for recovery.",
                     sum(len(r.checkpoint["blob"]) for r in sessions.values() if r.checkpoint))
        yield _counter("dp_steps", "Physics steps taken, all sessions.", sum(s["steps"] for s in stats))
        steps: dict[str, int] = {}
        for s in stats:
            steps.update(s.get("session_steps", {}))
        g = GaugeMetricFamily("dp_session_steps", "Step index of each session.", labels=["session"])
        for sid in sessions:
            if sid in steps:
                g.add_metric([sid], steps[sid])
        yield g
        yield _counter("dp_step_overruns", "Times a session fell more than 1 s behind real time and was "
                                           "re-anchored.", sum(s["overruns"] for s in stats))
        buckets, lat_sum, _, lat_max = e.lateness()
        cum, rows = 0, []
        for le, n in zip([f"{b:g}" for b in LATENESS_BUCKETS] + ["+Inf"], buckets):
            cum += n
            rows.append((le, cum))
        yield HistogramMetricFamily("dp_step_lateness_seconds", "Wall-clock time a physics step finished after it "
                                    "was due.", buckets=rows, sum_value=lat_sum)
        yield _gauge("dp_step_lateness_max_seconds", "Largest step lateness in the last second.", lat_max)

        clients = [(rec, c) for rec in sessions.values() for c in rec.clients.values()]
        yield _gauge("dp_clients", "Websocket clients streaming now.", len(clients))
        sent = CounterMetricFamily("dp_client_frames_sent", "State frames sent to each connected client.",
                                   labels=["session", "client"])
        dropped = CounterMetricFamily("dp_client_frames_dropped", "State frames dropped for each connected "
                                      "client because it had not taken the previous one.", labels=["session", "client"])
        for rec, c in clients:
            sent.add_metric([rec.id, str(c.id)], c.sent)
            dropped.add_metric([rec.id, str(c.id)], c.dropped)
        yield sent
        yield dropped
        total_sent = (sum(r.frames_sent for r in sessions.values()) + sum(c.sent for _, c in clients)
                      + e.counters["frames_sent"])
        total_dropped = (sum(r.frames_dropped for r in sessions.values()) + sum(c.dropped for _, c in clients)
                         + e.counters["frames_dropped"])
        yield _counter("dp_frames_sent", "State frames sent, all clients ever.", total_sent)
        yield _counter("dp_frames_dropped", "State frames dropped, all clients ever.", total_dropped)
        cmds = CounterMetricFamily("dp_commands", "Commands received, by type.", labels=["type"])
        for kind, n in sorted(e.counters["commands"].items()):
            cmds.add_metric([kind], n)
        yield cmds
        yield _counter("dp_command_errors", "Commands refused.", e.counters["command_errors"])
        cpu = CounterMetricFamily("dp_process_cpu_seconds", "CPU time used (user + system) by each server process.",
                                  labels=["process"])
        cpu.add_metric(["web"], time.process_time())
        if e.mode == "process":
            for s in stats:
                cpu.add_metric([f"worker{s['index']}"], s["cpu"])
        yield cpu
        rc = e.recorder
        if rc is not None:
            yield _counter("dp_record_commits", "Transactions committed by the recording database's writer.",
                           rc.commits)
            yield _counter("dp_record_rows", "Writes (log entries, checkpoints, sessions) committed.", rc.rows)
            yield _counter("dp_record_errors", "Recording writes that failed (the sessions went on).", rc.errors)
        viewer = self.viewer()
        if viewer is not None:
            yield _gauge("dp_viser_clients", "Browsers connected to the 3D view.", viewer.client_count())
            yield _counter("dp_viser_updates", "Pose updates sent to the 3D view.", viewer.updates)


def _gauge(name: str, doc: str, value: float) -> GaugeMetricFamily:
    return GaugeMetricFamily(name, doc, value=value)


def _counter(name: str, doc: str, value: float) -> CounterMetricFamily:
    return CounterMetricFamily(name, doc, value=value)


def registry(engine, viewer=lambda: None) -> CollectorRegistry:
    reg = CollectorRegistry(auto_describe=False)
    reg.register(EngineCollector(engine, viewer))
    return reg


def render(reg: CollectorRegistry) -> tuple[bytes, str]:
    """(body, content type) of the text exposition format."""
    return generate_latest(reg), CONTENT_TYPE_LATEST

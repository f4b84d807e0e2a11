"""Soak: many sessions at a high speed-up for a long time, each with a streaming client.

    .venv/bin/python bench/soak.py [--minutes 20] [--sessions 20] [--speed 10] [--json out/soak.json]

Starts `python -m server` (2 workers, no 3D view), creates N "training" sessions at `speed`× real time
(joystick mode, a joystick command every few seconds, so every event log grows and is checkpointed and
trimmed as it would be in use), and one websocket client per session at 20 Hz. Every `--sample` s it
records:
  - memory: resident set of the web process and of each worker (/proc/<pid>/status VmRSS);
  - lateness: mean and max step lateness over the window (from the /metrics histogram's sum and count,
    and the workers' max), overruns (a session more than 1 s behind, re-anchored);
  - frames: received by the clients per second, dropped by the server (/metrics), longest gap a client saw.
At the end: memory growth from the end of the warm-up (first sample after `--warmup` s) to the last
sample (goal < 5 %), the lateness drift (last window against the first), the frames dropped.
"""
from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from pathlib import Path

import httpx
import websockets

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from server.testing import ServerProcess  # noqa: E402

RATE = 20


def rss_mb(pid: int) -> float:
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:          # replaced between the health answer and now
        return 0.0
    for ln in text.splitlines():
        if ln.startswith("VmRSS:"):
            return int(ln.split()[1]) / 1024
    return float("nan")


def metrics(text: str) -> dict[str, float]:
    out = {}
    for ln in text.splitlines():
        if ln and not ln.startswith("#"):
            k, v = ln.rsplit(" ", 1)
            out[k] = float(v)
    return out


class Client:
    def __init__(self, url: str):
        self.url = url
        self.frames = 0
        self.last = None
        self.max_gap = 0.0
        self.ws = None

    async def run(self) -> None:
        while True:
            try:
                async with websockets.connect(self.url, max_size=1 << 22, open_timeout=30) as ws:
                    self.ws = ws
                    async for raw in ws:
                        if raw.startswith('{"type":"state"'):
                            now = time.monotonic()
                            if self.last is not None:
                                self.max_gap = max(self.max_gap, now - self.last)
                            self.last = now
                            self.frames += 1
            except (websockets.ConnectionClosed, OSError):
                self.ws, self.last = None, None
                await asyncio.sleep(0.5)

    def take_gap(self) -> float:
        g, self.max_gap = self.max_gap, 0.0
        return g


async def steer(http: httpx.AsyncClient, sessions: list[dict], until: float) -> int:
    """A joystick command to one session after another, ~4 per second in all."""
    n, i = 0, 0
    while time.monotonic() < until:
        s = sessions[i % len(sessions)]
        i += 1
        r = await http.post(f"/api/sessions/{s['id']}/commands/joystick", headers={"X-Control-Token":
                            s["control_token"]}, json={"surge": 0.3 * ((i % 5) - 2) / 2, "sway": 0.1, "yaw": 0.0})
        n += r.status_code == 200
        await asyncio.sleep(0.25)
    return n


async def soak(base: str, pid: int, a: argparse.Namespace) -> dict:
    async with httpx.AsyncClient(base_url=base, timeout=30.0) as http:
        async def worker_pids() -> list[int]:     # asked each time: a worker found hung is replaced
            return [w["pid"] for w in (await http.get("/api/health")).json()["worker_detail"]]
        sessions = []
        for i in range(a.sessions):
            r = await http.post("/api/sessions", json={"scenario": "training", "seed": i + 1})
            r.raise_for_status()
            s = r.json()
            h = {"X-Control-Token": s["control_token"]}
            (await http.post(f"/api/sessions/{s['id']}/commands/speed", json={"factor": a.speed}, headers=h)
             ).raise_for_status()
            (await http.post(f"/api/sessions/{s['id']}/commands/mode", json={"mode": "joystick"}, headers=h)
             ).raise_for_status()
            sessions.append(s)
        ws_base = base.replace("http://", "ws://")
        clients = [Client(f"{ws_base}/ws/sessions/{s['id']}?rate={RATE}") for s in sessions]
        tasks = [asyncio.create_task(c.run()) for c in clients]
        t_start = time.monotonic()
        t_end = t_start + a.minutes * 60
        steering = asyncio.create_task(steer(http, sessions, t_end))
        rows, prev = [], None
        while True:
            await asyncio.sleep(a.sample)
            now = time.monotonic()
            m = metrics((await http.get("/metrics")).text)
            infos = (await http.get("/api/sessions", params={"limit": 500})).json()
            workers = await worker_pids()
            row = {"t": round(now - t_start, 1), "web_mb": round(rss_mb(pid), 1),
                   "workers_mb": round(sum(rss_mb(w) for w in workers), 1), "worker_pids": workers,
                   "lat_sum": m.get("dp_step_lateness_seconds_sum", 0.0),
                   "lat_count": m.get("dp_step_lateness_seconds_count", 0.0),
                   "lat_max_ms": round(1000 * m.get("dp_step_lateness_max_seconds", 0.0), 2),
                   "overruns": m.get("dp_step_overruns_total", 0.0),
                   "dropped": m.get("dp_frames_dropped_total", 0.0),
                   "frames": sum(c.frames for c in clients), "gap_ms": round(1000 * max(c.take_gap() for c in clients)),
                   "behind_s": round(max((x.get("behind_s") or 0.0) for x in infos), 3),
                   "events": sum(x.get("events", 0) for x in infos), "worker_failures": m.get(
                       "dp_worker_failures_total", 0.0)}
            if prev is not None:
                dn = row["lat_count"] - prev["lat_count"]
                row["lat_mean_ms"] = round(1000 * (row["lat_sum"] - prev["lat_sum"]) / dn, 3) if dn else None
                row["fps"] = round((row["frames"] - prev["frames"]) / (row["t"] - prev["t"]) / len(clients), 2)
                row["steps_per_s"] = round(dn / (row["t"] - prev["t"]))
            rows.append(row)
            print(json.dumps({k: v for k, v in row.items() if k not in ("lat_sum", "lat_count", "worker_pids")}),
                  flush=True)
            prev = row
            if now >= t_end:
                break
        cmds = await steering
        for t in tasks:
            t.cancel()
    warm = next((r for r in rows if r["t"] >= a.warmup), rows[0])
    last = rows[-1]
    timed = [r for r in rows if r.get("lat_mean_ms") is not None]
    mem0, mem1 = warm["web_mb"] + warm["workers_mb"], last["web_mb"] + last["workers_mb"]
    expected = RATE * len(sessions) * (last["t"] - warm["t"])
    return {"minutes": a.minutes, "sessions": a.sessions, "speed": a.speed, "rate_hz": RATE,
            "commands_sent": cmds, "samples": rows,
            "memory_mb": {"warm": round(mem0, 1), "end": round(mem1, 1),
                          "growth_pct": round(100 * (mem1 - mem0) / mem0, 2),
                          "web_growth_pct": round(100 * (last["web_mb"] - warm["web_mb"]) / warm["web_mb"], 2)},
            "lateness_ms": {"first_mean": timed[0]["lat_mean_ms"] if timed else None,
                            "last_mean": timed[-1]["lat_mean_ms"] if timed else None,
                            "max": max(r["lat_max_ms"] for r in rows)},
            "overruns": last["overruns"], "frames_dropped": last["dropped"],
            "frames_received_after_warmup": last["frames"] - warm["frames"], "frames_expected": round(expected),
            "longest_gap_ms": max(r["gap_ms"] for r in rows[1:]) if len(rows) > 1 else None,
            "worker_failures": last["worker_failures"],
            "workers_replaced": len({q for r in rows for q in r["worker_pids"]}) - len(rows[0]["worker_pids"])}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=20.0)
    p.add_argument("--sessions", type=int, default=20)
    p.add_argument("--speed", type=float, default=10.0)
    p.add_argument("--sample", type=float, default=30.0, help="seconds between samples")
    p.add_argument("--warmup", type=float, default=120.0, help="seconds before the memory baseline")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    a.warmup = min(a.warmup, a.minutes * 60 / 4)
    args = ["--workers", "2", "--no-viser", "--max-sessions", str(a.sessions + 5), "--idle-timeout", "0"]
    with ServerProcess(args) as srv:
        out = asyncio.run(soak(srv.url, srv.proc.pid, a))
    summary = {k: v for k, v in out.items() if k != "samples"}
    print(json.dumps(summary, indent=1))
    if a.json:
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

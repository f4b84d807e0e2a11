"""The recording database under load: commands per second sustained with durability on, and the seek time of
a 30-minute session.

    nice -n 10 .venv/bin/python bench/storage.py [--seconds 10] [--sessions 4] [--clients 8] [--minutes 30]
                                                 [--database-url URL | --postgresql] [--json out/storage.json]

1. Throughput: `python -m server` (1 worker, no 3D view, the command rate limit lifted), `--sessions` paused
   sessions, `--clients` threads each sending joystick commands to one of them as fast as the answers come,
   for `--seconds`. Every answered command was committed first (server/store.py Recorder.durable). The same
   run with `--no-record` is the baseline: the ratio is what durability costs.
2. Seek: one session stepped through `--minutes` of simulated time (with a command every 10 s), then 20
   seeks to random times (GET /api/recordings/{id}/frame) and one play request (25 frames): their wall times.
"""
from __future__ import annotations

import argparse
import json
import random
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from server.testing import PostgresServer, ServerProcess  # noqa: E402


def throughput(args_db: list[str], seconds: float, sessions: int, clients: int) -> dict:
    args = ["--workers", "1", "--no-viser", "--idle-timeout", "0", "--command-rate", "100000", *args_db]
    with ServerProcess(args) as srv:
        c = httpx.Client(base_url=srv.url, timeout=30)
        ss = []
        for i in range(sessions):
            s = c.post("/api/sessions", json={"scenario": "calm", "seed": i + 1}).json()
            c.post(f"/api/sessions/{s['id']}/commands/pause", headers={"X-Control-Token": s["control_token"]})
            ss.append(s)
        counts = [0] * clients
        lat: list[float] = []
        stop = threading.Event()

        def client(k: int) -> None:
            s = ss[k % len(ss)]
            h = {"X-Control-Token": s["control_token"]}
            with httpx.Client(base_url=srv.url, timeout=30) as cc:
                i = 0
                while not stop.is_set():
                    i += 1
                    t0 = time.perf_counter()
                    r = cc.post(f"/api/sessions/{s['id']}/commands/joystick",
                                json={"surge": (i % 100) / 100, "sway": 0.0, "yaw": 0.0}, headers=h)
                    if r.status_code == 200:
                        counts[k] += 1
                        lat.append(time.perf_counter() - t0)
        threads = [threading.Thread(target=client, args=(k,)) for k in range(clients)]
        for t in threads:
            t.start()
        time.sleep(1.0)                       # warm-up
        n0, t0 = sum(counts), time.perf_counter()
        time.sleep(seconds)
        n1, t1 = sum(counts), time.perf_counter()
        stop.set()
        for t in threads:
            t.join(30)
        m = c.get("/metrics").text
        commits = next((float(ln.split()[-1]) for ln in m.splitlines() if ln.startswith("dp_record_commits_total")),
                       None)
        lat.sort()
        return {"commands_per_s": (n1 - n0) / (t1 - t0), "p50_ms": 1e3 * lat[len(lat) // 2],
                "p99_ms": 1e3 * lat[int(len(lat) * 0.99)], "commits": commits, "answered": sum(counts)}


def seek(args_db: list[str], minutes: float) -> dict:
    args = ["--workers", "1", "--no-viser", "--idle-timeout", "0", "--command-rate", "100000", *args_db]
    with ServerProcess(args) as srv:
        c = httpx.Client(base_url=srv.url, timeout=120)
        s = c.post("/api/sessions", json={"scenario": "training", "seed": 1}).json()
        sid, h = s["id"], {"X-Control-Token": s["control_token"]}

        def cmd(kind, body=None):
            r = c.post(f"/api/sessions/{sid}/commands/{kind}", json=body or {}, headers=h)
            r.raise_for_status()
            return r.json()
        at = cmd("pause")["step"]
        total = int(minutes * 60 / 0.02)
        rng = random.Random(1)
        t0 = time.perf_counter()
        at = cmd("step", {"n": 250})["step"]          # the observer settles before the DP modes are allowed
        at = cmd("step", {"n": 250})["step"]
        cmd("setpoint", {"north": 0.0, "east": 0.0, "heading_deg": 0.0})
        c.post(f"/api/sessions/{sid}/commands/mode", json={"mode": "auto_position"}, headers=h)
        while at < total:
            at = cmd("step", {"n": min(250, total - at)})["step"]
            if at % 500 == 0:           # a command every 10 s of simulated time
                cmd("setpoint", {"north": rng.uniform(-0.3, 0.3), "east": rng.uniform(-0.3, 0.3), "heading_deg":
                                 rng.uniform(-10, 10)})
        build = time.perf_counter() - t0
        info = c.get(f"/api/recordings/{sid}", headers=h).json()
        times = []
        for _ in range(20):
            step = rng.randrange(0, total)
            t = time.perf_counter()
            r = c.get(f"/api/recordings/{sid}/frame", params={"step": step}, headers=h)
            r.raise_for_status()
            times.append(time.perf_counter() - t)
        t = time.perf_counter()
        c.get(f"/api/recordings/{sid}/frames", params={"step": total // 2, "count": 25, "stride": 5}, headers=h)
        play = time.perf_counter() - t
        times.sort()
        return {"minutes": minutes, "steps": total, "build_s": build, "events": info["events"],
                "checkpoints": info["checkpoints"], "seek_mean_s": sum(times) / len(times), "seek_p50_s": times[10],
                "seek_max_s": times[-1], "play_25_frames_s": play}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--sessions", type=int, default=4)
    p.add_argument("--clients", type=int, default=8)
    p.add_argument("--minutes", type=float, default=30.0)
    p.add_argument("--database-url", default=None)
    p.add_argument("--postgresql", action="store_true", help="a throw-away PostgreSQL server (server/testing.py)")
    p.add_argument("--json", default=None)
    a = p.parse_args(argv)
    pg = None
    try:
        if a.postgresql:
            pg = PostgresServer().start()

        def db() -> list[str]:
            if pg is not None:
                return ["--database-url", pg.new_database()]
            if a.database_url:
                return ["--database-url", a.database_url]
            return ["--data-dir", tempfile.mkdtemp(prefix="dp-bench-storage-")]
        base = throughput(["--no-record"], a.seconds, a.sessions, a.clients)
        print(f"no recording:  {base['commands_per_s']:7.0f} commands/s  p50 {base['p50_ms']:.1f} ms  "
              f"p99 {base['p99_ms']:.1f} ms")
        rec = throughput(db(), a.seconds, a.sessions, a.clients)
        print(f"durable:       {rec['commands_per_s']:7.0f} commands/s  p50 {rec['p50_ms']:.1f} ms  "
              f"p99 {rec['p99_ms']:.1f} ms  ({rec['answered']} answered in {rec['commits']:.0f} commits)")
        print(f"ratio durable / none: {rec['commands_per_s'] / base['commands_per_s']:.2f}")
        sk = seek(db(), a.minutes)
        print(f"seek in a {a.minutes:g}-minute session ({sk['steps']} steps, {sk['events']} events, "
              f"{sk['checkpoints']} checkpoints; built in {sk['build_s']:.0f} s): mean {sk['seek_mean_s']:.3f} s, "
              f"p50 {sk['seek_p50_s']:.3f} s, max {sk['seek_max_s']:.3f} s; "
              f"25 frames played {sk['play_25_frames_s']:.3f} s")
        if a.json:
            Path(a.json).parent.mkdir(parents=True, exist_ok=True)
            Path(a.json).write_text(json.dumps({"baseline": base, "durable": rec, "seek": sk}, indent=1))
    finally:
        if pg is not None:
            pg.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())

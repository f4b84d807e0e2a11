"""Sessions held in real time: N sessions on the running server, each with one streaming client.

    .venv/bin/python bench/sessions.py [--levels 1 10 50 100] [--seconds 10] [--json out/sessions.json]

Starts `python -m server` (2 worker processes, the 3D view on, no viser client), and for each N:
N sessions of the "training" scenario in DP (auto_position), except up to 5 probe sessions in
joystick mode; one websocket client per session at 20 Hz. After a warm-up it measures, over the
window: step lateness p50/p99 (from the /metrics histogram, interpolated in the bucket), state
frames delivered per second, server CPU per session (all server processes, from
/proc, the web process and its workers), and joystick-to-frame latency: a probe flips the joystick surge and
times the first frame whose commanded thrust (gnc.tau_cmd) shows the new value.

Baseline, measured in the same run: the bare cost of one real-time session in-process (50 steps
of Simulation + DPSystem in auto_position and 20 snapshots as JSON per second). The ratio
server-CPU-per-session / bare cost is the server's overhead factor.
Goals (docs/benchmarks.md): 100 sessions with p99 lateness below one control period (40 ms); joystick p99 < 100 ms;
the fast-core goal is the same at 500 sessions (`--levels 1 100 500`; --max-sessions follows the largest level).
The clients run on the same 2-core machine, so their CPU competes with the server's (reported).
"""
from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import random
import sys
import time
from pathlib import Path

import httpx
import websockets

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from server.host import LATENESS_BUCKETS  # noqa: E402
from server.testing import ServerProcess  # noqa: E402

CONTROL_PERIOD = 0.04
N_PROBES = 5
RATE = 20


def machine_busy() -> float:
    """CPU seconds the whole machine has been busy (all processes), from /proc/stat."""
    f = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = f[3] + (f[4] if len(f) > 4 else 0)
    return (sum(f[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def parse_metrics(text: str) -> dict[str, float]:
    out = {}
    for ln in text.splitlines():
        if ln and not ln.startswith("#"):
            k, v = ln.rsplit(" ", 1)
            out[k] = float(v)
    return out


def histogram(m: dict[str, float]) -> list[float]:
    les = [str(b) for b in LATENESS_BUCKETS] + ["+Inf"]
    return [m.get(f'dp_step_lateness_seconds_bucket{{le="{le}"}}', 0.0) for le in les]


def quantile(cum0: list[float], cum1: list[float], q: float) -> float:
    """q-quantile of the observations between two cumulative histograms, linear inside a bucket."""
    cum = [b - a for a, b in zip(cum0, cum1)]
    total = cum[-1]
    if total <= 0:
        return math.nan
    target = q * total
    lo, prev = 0.0, 0.0
    for le, c in zip(list(LATENESS_BUCKETS) + [math.inf], cum):
        if c >= target:
            if math.isinf(le):
                return math.inf
            return lo + (le - lo) * (target - prev) / max(c - prev, 1e-12)
        lo, prev = le, c
    return math.inf


def proc_cpu(pid: int) -> float:
    """CPU seconds (user + system) of a process and all its descendants, from /proc.
    (The workers report their CPU in /metrics only once a second, late when they are saturated.)"""
    total, todo = 0.0, [pid]
    tick = os.sysconf("SC_CLK_TCK")
    while todo:
        p = todo.pop()
        try:
            fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
            for task in Path(f"/proc/{p}/task").iterdir():
                todo += [int(c) for c in (task / "children").read_text().split()]
        except (FileNotFoundError, ProcessLookupError):
            continue
    return total


def pct(xs: list[float], q: float) -> float:
    if not xs:
        return math.nan
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))]


def bare_session_cost(seconds: float = 5.0) -> float:
    """CPU seconds per second of one real-time session, in-process, no server."""
    from server.session import new_simulation
    sim, dp, _ = new_simulation("training", 1)
    sim.run(1.0)
    if dp is not None:
        dp.request_mode("auto_position")
    sim.run(1.0)
    n = int(round(seconds / sim.dt))
    every = int(round(1.0 / RATE / sim.dt * 1000))  # frames: 20 Hz on a 50 Hz step grid → every 2.5 steps
    t0 = time.process_time()
    acc = 0
    for _k in range(n):
        sim.step()
        acc += 1000
        if acc >= every:
            acc -= every
            json.dumps(sim.snapshot())
    return (time.process_time() - t0) / seconds


class Client:
    def __init__(self, url: str, probe: bool):
        self.url = url
        self.probe = probe
        self.frames = 0
        self.latencies: list[float] = []
        self.pending: tuple[float, float] | None = None   # (t_send, target tau_cmd[0])
        self.ws = None
        self.stop = False

    async def run(self) -> None:
        async with websockets.connect(self.url, max_size=1 << 22, open_timeout=30) as ws:
            self.ws = ws
            async for raw in ws:
                if self.stop:
                    break
                if not raw.startswith('{"type":"state"'):
                    continue
                self.frames += 1
                if self.probe and self.pending is not None:
                    t_send, target = self.pending
                    tau = json.loads(raw)["gnc"]["tau_cmd"][0]
                    if abs(tau - target) <= 1e-6 * max(1.0, abs(target)):
                        self.latencies.append(time.monotonic() - t_send)
                        self.pending = None

    async def flip_joystick(self, capacity: float, until: float) -> None:
        sign = 1.0
        while time.monotonic() < until:
            await asyncio.sleep(0.45 + 0.3 * random.random())
            if self.ws is None:
                continue
            sign = -sign
            self.pending = (time.monotonic(), 0.5 * sign * capacity)
            await self.ws.send(json.dumps({"type": "joystick", "surge": 0.5 * sign, "sway": 0.0, "yaw": 0.0}))


async def level(base: str, pid: int, n: int, seconds: float, warmup: float) -> dict:
    async with httpx.AsyncClient(base_url=base, timeout=30.0) as http:
        sessions = []
        for i in range(n):
            r = await http.post("/api/sessions", json={"scenario": "training", "seed": i + 1})
            r.raise_for_status()
            sessions.append(r.json())
        await asyncio.sleep(0.5)       # the observer needs its first position fix before DP
        n_probe = min(n, N_PROBES)
        for i, s in enumerate(sessions):
            mode = "joystick" if i < n_probe else "auto_position"
            h = {"X-Control-Token": s["control_token"]}
            for _ in range(20):
                r = await http.post(f"/api/sessions/{s['id']}/commands/mode", json={"mode": mode}, headers=h)
                if r.status_code == 200:
                    break
                await asyncio.sleep(0.2)
            r.raise_for_status()
        ws_base = base.replace("http://", "ws://")
        clients = [Client(f"{ws_base}/ws/sessions/{s['id']}?rate={RATE}&token={s['control_token']}", i < n_probe)
                   for i, s in enumerate(sessions)]
        tasks = [asyncio.create_task(c.run()) for c in clients]
        state = (await http.get(f"/api/sessions/{sessions[0]['id']}/state")).json()
        capacity = state["gnc"]["capacity"][0]
        await asyncio.sleep(warmup)
        m0 = parse_metrics((await http.get("/metrics")).text)
        f0 = sum(c.frames for c in clients)
        for c in clients:
            c.latencies.clear()
        t0, cpu_b0, cpu_s0, busy0 = time.monotonic(), time.process_time(), proc_cpu(pid), machine_busy()
        flips = [asyncio.create_task(c.flip_joystick(capacity, t0 + seconds)) for c in clients if c.probe]
        await asyncio.sleep(seconds)
        m1 = parse_metrics((await http.get("/metrics")).text)
        f1 = sum(c.frames for c in clients)
        wall, cpu_b, cpu_s = time.monotonic() - t0, time.process_time() - cpu_b0, proc_cpu(pid) - cpu_s0
        busy = machine_busy() - busy0
        for c in clients:
            c.stop = True
        for t in flips + tasks:
            t.cancel()
        await asyncio.gather(*flips, *tasks, return_exceptions=True)
        for s in sessions:
            await http.delete(f"/api/sessions/{s['id']}", headers={"X-Control-Token": s["control_token"]})
    h0, h1 = histogram(m0), histogram(m1)
    lat = [x for c in clients for x in c.latencies]
    cpu = cpu_s / wall
    return {
        "sessions": n, "seconds": round(wall, 2),
        "steps_per_s": (m1["dp_steps_total"] - m0["dp_steps_total"]) / wall,
        "lateness_p50_ms": 1e3 * quantile(h0, h1, 0.50), "lateness_p99_ms": 1e3 * quantile(h0, h1, 0.99),
        "lateness_max_ms": 1e3 * m1.get("dp_step_lateness_max_seconds", math.nan),
        "overruns": m1["dp_step_overruns_total"] - m0["dp_step_overruns_total"],
        "frames_per_s": (f1 - f0) / wall, "frames_per_s_per_client": (f1 - f0) / wall / n,
        "dropped": m1.get("dp_frames_dropped_total", 0) - m0.get("dp_frames_dropped_total", 0),
        "server_cpu_cores": cpu, "cpu_per_session_pct": 100.0 * cpu / n,
        "bench_client_cpu_cores": cpu_b / wall,
        "other_load_cores": max(0.0, (busy - cpu_s - cpu_b) / wall),   # other people's processes on the machine
        "joystick_samples": len(lat), "joystick_p50_ms": 1e3 * pct(lat, 0.5), "joystick_p99_ms": 1e3 * pct(lat, 0.99),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--levels", type=int, nargs="+", default=[1, 10, 50, 100])
    p.add_argument("--seconds", type=float, default=10.0, help="measuring window per level")
    p.add_argument("--warmup", type=float, default=3.0)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    bare = bare_session_cost()
    print(f"baseline: one real-time session in-process (50 steps/s DP + 20 frames/s) = {100 * bare:.2f} % of a core")
    rows = []
    with ServerProcess(["--workers", str(a.workers), "--max-sessions", str(max(a.levels)),
                        "--idle-timeout", "0"]) as srv:
        for n in a.levels:
            r = asyncio.run(level(srv.url, srv.proc.pid, n, a.seconds, a.warmup))
            r["overhead_ratio"] = r["cpu_per_session_pct"] / (100 * bare)
            rows.append(r)
            print(f"N={n:4d}  steps/s {r['steps_per_s']:7.0f}  lateness p50 {r['lateness_p50_ms']:6.2f} ms  "
                  f"p99 {r['lateness_p99_ms']:6.2f} ms  max {r['lateness_max_ms']:6.1f} ms  overruns "
                  f"{r['overruns']:.0f}  "
                  f"frames/s {r['frames_per_s']:7.1f} ({r['frames_per_s_per_client']:.1f}/client, dropped "
                  f"{r['dropped']:.0f})  "
                  f"server CPU {r['server_cpu_cores']:.2f} cores = {r['cpu_per_session_pct']:.2f} %/session "
                  f"(x{r['overhead_ratio']:.2f} baseline)  clients CPU {r['bench_client_cpu_cores']:.2f} cores  "
                  f"other load {r['other_load_cores']:.2f} cores  "
                  f"joystick->frame p50 {r['joystick_p50_ms']:.0f} ms p99 {r['joystick_p99_ms']:.0f} ms "
                  f"(n={r['joystick_samples']})", flush=True)
    top = rows[-1]
    ok_rt = top["lateness_p99_ms"] < 1e3 * CONTROL_PERIOD and top["overruns"] == 0
    ok_js = all(r["joystick_p99_ms"] < 100 for r in rows)
    print(f"goal: N={top['sessions']} p99 lateness < {1e3 * CONTROL_PERIOD:.0f} ms: {'PASS' if ok_rt else 'FAIL'}; "
          f"joystick p99 < 100 ms at every N: {'PASS' if ok_js else 'FAIL'}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"baseline_cpu_per_session": bare, "levels": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The A/B view's thesis-run button, timed end to end against the real server (docs/benchmarks.md).

    .venv/bin/python bench/thesis_run.py [--repeat 2] [--sessions 2]

What the button does, through HTTP: POST /api/thesis-run (α_max 0/10/20/32°, seed 1, 60 s), poll
GET /api/thesis-run/{id} until done, fetch result.json and plot.png. Measured from the POST to the
last byte of the plot. A twin session runs in real time meanwhile (the button must not slow the
sessions): its simulated time over the wall time is reported. Baseline, in the same run: the CLI
    python -m sim.experiments.rudder_step --alpha-max 0 10 20 32 --json out.json --plot out.png
as a subprocess; the job's JSON must equal the CLI's exactly. Goal: the job within 60 s.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from server.testing import ServerProcess  # noqa: E402

TWIN = {"a": {"allocation": "pinv"}, "b": {"allocation": "rudder", "alpha_max_deg": 32}}
BUDGET_S = 60.0


def cli(tmp: Path) -> tuple[float, dict]:
    out, png = tmp / "cli.json", tmp / "cli.png"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "sim.experiments.rudder_step", "--alpha-max", "0", "10", "20", "32",
                    "--json", str(out), "--plot", str(png)], cwd=ROOT, check=True, capture_output=True)
    return time.perf_counter() - t0, json.loads(out.read_text())


def button(http: httpx.Client) -> tuple[float, dict, int, list[float], float]:
    t0 = time.perf_counter()
    job = http.post("/api/thesis-run", json={"alpha_max": [0, 10, 20, 32], "seed": 1, "duration": 60}).json()
    progress, worst = [], 0.0
    while True:
        q = time.perf_counter()
        st = http.get(f"/api/thesis-run/{job['id']}").json()
        worst = max(worst, time.perf_counter() - q)
        progress.append(st["progress"])
        if st["status"] != "running":
            break
        time.sleep(0.25)              # the page polls every 250 ms
    if st["status"] != "done":
        raise SystemExit(f"thesis run failed: {st['error']}")
    result = http.get(f"/api/thesis-run/{job['id']}/result.json").json()
    png = http.get(f"/api/thesis-run/{job['id']}/plot.png").content
    return time.perf_counter() - t0, result, len(png), progress, worst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=2, help="button presses (the first one starts the job process)")
    ap.add_argument("--sessions", type=int, default=1, help="twin sessions running in real time meanwhile")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        t_cli, ref = cli(Path(tmp))
    print(f"baseline: CLI subprocess {t_cli:.2f} s (4 x 60 s closed loop, JSON + plot)")
    ok = True
    with ServerProcess(["--workers", "1", "--no-viser"]) as srv, httpx.Client(base_url=srv.url, timeout=30) as http:
        sids = [http.post("/api/sessions", json={"scenario": "training", "seed": i + 1, "twin": TWIN}).json()["id"]
                for i in range(a.sessions)]
        for k in range(a.repeat):
            t_sim0 = [http.get(f"/api/sessions/{s}").json()["t"] for s in sids]
            w0 = time.perf_counter()
            wall, result, png_bytes, progress, worst = button(http)
            elapsed = time.perf_counter() - w0
            t_sim1 = [http.get(f"/api/sessions/{s}").json()["t"] for s in sids]
            rt = min((b - c) / elapsed for b, c in zip(t_sim1, t_sim0)) if sids else float("nan")
            same = result == ref
            ok &= same and wall <= BUDGET_S
            r32 = result["ratios_to_alpha0"]["32"]
            print(f"press {k + 1}: button job {wall:.2f} s end to end ({wall / t_cli:.2f}x the CLI), "
                  f"budget {BUDGET_S:g} s: {'met' if wall <= BUDGET_S else 'MISSED'}; "
                  f"{len(progress)} progress polls, slowest status answer {worst * 1e3:.0f} ms; "
                  f"plot {png_bytes / 1e3:.0f} kB")
            print(f"         numbers equal the CLI's: {same} (32°: peak main {r32['peak_main']:.3f}, "
                  f"peak bow {r32['peak_bow']:.3f}, E main {r32['energy_main']:.3f}, E bow {r32['energy_bow']:.3f}); "
                  f"twin sessions meanwhile at {rt:.3f}x real time (slowest of {len(sids)})")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())

"""The OpenAPI schema is honest: schemathesis (pinned in the test extras) fuzzes every operation of the
running server with `--checks all` and finds nothing: no 500, no answer outside the documented status
codes and schemas, no valid request refused, no invalid one accepted.

The fuzzer gets a real session id and its control token, so the session's routes are reached rather
than answered 404; the DELETE of that session is left out (it would end the run's own session).
The thesis run is left out here as well: each accepted request starts minutes of CPU in the job helper,
which would crowd the 2 cores of the test machine; `make fuzz` includes it and runs far longer
(DP_FUZZ_EXAMPLES, DP_FUZZ_SEED, DP_FUZZ_ALL=1).
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from server.testing import ServerProcess

EXAMPLES = int(os.environ.get("DP_FUZZ_EXAMPLES", "8"))      # per operation; ~4000 cases with the coverage phase
SEED = os.environ.get("DP_FUZZ_SEED", "1")
EVERYTHING = os.environ.get("DP_FUZZ_ALL") == "1"


def test_schemathesis_finds_nothing(tmp_path):
    cli = Path(sys.executable).with_name("schemathesis")
    if not cli.exists():
        cli = shutil.which("schemathesis")
        if cli is None:
            pytest.skip("schemathesis is not installed (make install-test)")
    args = ["--workers", "1", "--no-viser", "--scenario", "calm", "--max-sessions", "6", "--idle-timeout", "0"]
    with ServerProcess(args) as srv:
        s = httpx.post(srv.url + "/api/sessions", json={"scenario": "calm", "seed": 1}).json()
        (tmp_path / "schemathesis.toml").write_text(f'[parameters]\n"path.sid" = "{s["id"]}"\n')
        cmd = [str(cli), "run", srv.url + "/openapi.json", "--checks", "all", "--max-examples", str(EXAMPLES),
               "--seed", SEED, "--header", f"X-Control-Token: {s['control_token']}", "--no-color",
               "--exclude-operation-id", "delete_session_api_sessions__sid__delete", "--request-timeout", "20"]
        if not EVERYTHING:
            cmd += ["--exclude-operation-id", "thesis_start_api_thesis_run_post"]
        p = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=3600)
        server_log = srv.log()
    out = p.stdout + p.stderr
    m = re.search(r"(\d+) generated", out)
    cases = int(m.group(1)) if m else 0
    summary = out[out.rfind("SUMMARY"):] if "SUMMARY" in out else out[-3000:]
    assert p.returncode == 0, f"schemathesis found problems:\n{out[-12000:]}"
    assert cases >= 1000, f"only {cases} cases:\n{summary}"
    assert "Traceback" not in server_log, server_log[-5000:]
    print(f"schemathesis: {cases} cases, nothing found")

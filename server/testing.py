"""Start the real server as a subprocess (tests, bench/sessions.py, the screenshot scripts).

    with ServerProcess(["--workers", "1"]) as srv:
        httpx.get(srv.url + "/api/health")
    srv.kill(); srv.start()        # a crash and a restart, on the same port

The first start takes any free port (--port 0) unless one is given; restarts keep the port.
Readiness is the "DP console: http://HOST:PORT/" line (the real port) followed by a successful
GET /api/health; the server's output goes to a log file for post-mortems.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
READY = re.compile(r"DP console: (http://\S+?)/?$")


class ServerProcess:
    def __init__(self, args: list[str] | None = None, timeout: float = 60.0, launcher: list[str] | None = None,
                 port: int = 0):
        self.args = list(args if args is not None else ["--workers", "1"])
        self.launcher = launcher or ["-m", "server"]   # e.g. ["bench/some_wrapper.py"]
        self.timeout = timeout
        self.port = port
        self.url = ""
        self.proc: subprocess.Popen | None = None
        self.log_path = Path(tempfile.mkstemp(prefix="dpserver-", suffix=".log")[1])
        self.data_dir: str | None = None
        self._lines: list[str] = []

    def start(self) -> ServerProcess:
        cmd = [sys.executable, *self.launcher, "--port", str(self.port), "--log-level", "warning", *self.args]
        if not {"--data-dir", "--database-url", "--no-record"} & set(self.args):
            if self.data_dir is None:        # a recording database of its own, kept over restarts
                self.data_dir = tempfile.mkdtemp(prefix="dpserver-data-")
            cmd += ["--data-dir", self.data_dir]
        if "--viser-port" not in self.args and "--no-viser" not in self.args:
            cmd += ["--viser-port", "0"]
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.url = ""
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     env=env)
        found = threading.Event()

        def pump(proc: subprocess.Popen) -> None:
            assert proc.stdout is not None
            with self.log_path.open("a") as log:
                for line in proc.stdout:
                    log.write(line)
                    log.flush()
                    self._lines.append(line)
                    m = READY.search(line.strip())
                    if m and not found.is_set():
                        self.url = m.group(1)
                        found.set()
            found.set()

        threading.Thread(target=pump, args=(self.proc,), daemon=True).start()
        if not found.wait(self.timeout) or not self.url:
            self.stop()
            raise RuntimeError(f"server did not start; log:\n{self.log()}")
        self.port = int(self.url.rsplit(":", 1)[1])      # a restart comes back on the same port
        deadline = time.monotonic() + self.timeout
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/api/health", timeout=2.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.stop()
        raise RuntimeError(f"server not healthy; log:\n{self.log()}")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self.proc = None

    def kill(self) -> None:
        """Hard stop, as a crash would be."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self.proc = None

    @property
    def ws_url(self) -> str:
        return self.url.replace("http://", "ws://", 1)

    def state(self, sid: str) -> dict:
        return httpx.get(f"{self.url}/api/sessions/{sid}/state", timeout=5.0).json()

    def log(self) -> str:
        return "".join(self._lines)

    def __enter__(self) -> ServerProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


PG_BIN = Path(os.environ.get("DP_PG_BIN", "/usr/lib/postgresql/15/bin"))


def free_port() -> int:
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PostgresServer:
    """A throw-away PostgreSQL server in a temporary directory on a free port (Debian's postgresql-15), for
    the recording database's tests and bench/storage.py. initdb refuses to run as root, so as root the
    server runs as the `postgres` user (runuser).

        with PostgresServer() as pg:
            url = pg.new_database()      # postgresql+psycopg://postgres@127.0.0.1:PORT/dbN
    """

    def __init__(self):
        self.dir: Path | None = None
        self.port = 0
        self._n = 0

    @staticmethod
    def missing() -> str | None:
        """Why no server can be started here (None: it can)."""
        for tool in ("initdb", "pg_ctl"):
            if not (PG_BIN / tool).exists():
                return f"PostgreSQL is not installed ({PG_BIN / tool} is missing; apt-get install postgresql-15)"
        if os.geteuid() == 0:
            import pwd
            try:
                pwd.getpwnam("postgres")
            except KeyError:
                return "running as root and there is no postgres user to run initdb as"
        return None

    def _run(self, *args: str) -> None:
        pre = ["runuser", "-u", "postgres", "--"] if os.geteuid() == 0 else []
        p = subprocess.run([*pre, *args], capture_output=True, text=True, timeout=120)
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(args[:2])} failed: {p.stdout}{p.stderr}")

    def start(self) -> PostgresServer:
        self.dir = Path(tempfile.mkdtemp(prefix="dp-pg-"))
        if os.geteuid() == 0:
            import pwd
            pw = pwd.getpwnam("postgres")
            os.chown(self.dir, pw.pw_uid, pw.pw_gid)
        data = self.dir / "data"
        self._run(str(PG_BIN / "initdb"), "-D", str(data), "-U", "postgres", "--auth=trust", "-E", "UTF8",
                  "--no-sync")
        self.port = free_port()
        opts = f"-p {self.port} -k {self.dir} -c listen_addresses=127.0.0.1"
        self._run(str(PG_BIN / "pg_ctl"), "-D", str(data), "-o", opts, "-l", str(self.dir / "log"), "-w", "start")
        return self

    def url(self, db: str = "postgres") -> str:
        return f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/{db}"

    def new_database(self) -> str:
        import psycopg
        self._n += 1
        name = f"db{self._n}"
        with psycopg.connect(f"host=127.0.0.1 port={self.port} user=postgres dbname=postgres",
                             autocommit=True) as conn:
            conn.execute(f"CREATE DATABASE {name}")
        return self.url(name)

    def stop(self) -> None:
        if self.dir is None:
            return
        try:
            self._run(str(PG_BIN / "pg_ctl"), "-D", str(self.dir / "data"), "-m", "immediate", "-w", "stop")
        except Exception:
            pass
        import shutil
        shutil.rmtree(self.dir, ignore_errors=True)
        self.dir = None

    def __enter__(self) -> PostgresServer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

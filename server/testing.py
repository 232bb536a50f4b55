"""`mofql serve` as a child process on a free loopback port, with its own database: the one
launcher of the tests and the benchmarks (and of anyone's integration tests).

    with ServeProcess(tmp_dir, workers=1) as service:
        httpx.get(f"{service.url}/v1/version")

The process runs in a session of its own; `stop` sends SIGTERM (the workers finish their
episode and hand their jobs back) and SIGKILLs the group after 30 s. Should the process
that started it die first (a test run killed mid-way), it gets a SIGTERM on Linux."""

from __future__ import annotations

import functools
import os
import resource
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import IO

import httpx

from server.lifeline import signal_on_parent_death

MOFQL = str(Path(sys.executable).with_name("mofql"))  # the installed command line


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _in_child(open_files: int | None) -> None:
    signal_on_parent_death(signal.SIGTERM)
    if open_files is not None:
        resource.setrlimit(resource.RLIMIT_NOFILE, (open_files, open_files))


class ServeProcess:
    """One `mofql serve` (API + `workers` worker processes). Its database is `database_url`
    (or the `MOFQL_DATABASE_URL` of `env`), else a SQLite file in `directory`, which also
    holds its log (`serve.log`); `serve` migrates it. `source` runs the service of another
    source tree (a before/after comparison), `mofql` the `mofql` command of another
    installation (a new virtual environment's, with none of this one's path), `args` are
    more `serve` options, `env` more settings (`MOFQL_...`); `open_files` sets its open-file
    limit (soft and hard, as `ulimit -n` would)."""

    def __init__(
        self,
        directory: Path,
        workers: int = 2,
        *,
        database_url: str | None = None,
        source: Path | None = None,
        mofql: Path | None = None,
        args: tuple[str, ...] = (),
        env: dict[str, str] | None = None,
        open_files: int | None = None,
    ) -> None:
        settings = dict(env or {})
        self.directory = directory
        self.database_url = (
            database_url
            or settings.pop("MOFQL_DATABASE_URL", None)
            or f"sqlite:///{directory / 'mofql.db'}"
        )
        self.workers, self.args, self.open_files = workers, args, open_files
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {**os.environ, "MOFQL_DATABASE_URL": self.database_url, **settings}
        self.command_line = [MOFQL]
        if mofql is not None:
            self.env.pop("PYTHONPATH", None)
            self.command_line = [str(mofql)]
        if source is not None:
            self.env["PYTHONPATH"] = str(source)
            self.command_line = [
                sys.executable,
                "-c",
                "import sys; from mofql.cli import main; sys.exit(main())",
            ]
        self.log = directory / "serve.log"
        self.process: subprocess.Popen | None = None
        self._log_file: IO[bytes] | None = None

    def start(self, timeout: float = 300.0, wait: bool = True) -> None:
        """Start it; with `wait`, until /readyz answers 200 (a worker has warmed up: one to
        four minutes on a fresh install, whose kernels are compiled first, depending on the
        machine and its load)."""
        self._log_file = self.log.open("ab")
        self.process = subprocess.Popen(
            [
                *self.command_line,
                "serve",
                "--port",
                str(self.port),
                "--workers",
                str(self.workers),
                *self.args,
            ],
            env=self.env,
            cwd=self.directory,
            stdout=self._log_file,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            # a test run killed mid-way takes its services with it (a SIGTERM: the service
            # stops its workers); the thread that starts one must outlive it (Linux ties the
            # signal to the starting thread)
            preexec_fn=functools.partial(_in_child, self.open_files),
        )
        if not wait:
            return
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"mofql serve exited:\n{self.said()}")
            try:
                if httpx.get(f"{self.url}/readyz", timeout=1).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        raise RuntimeError(f"mofql serve not ready after {timeout:g} s:\n{self.said()}")

    def said(self, lines: int = 40) -> str:
        """The end of its log without the access log's lines (the workers' and the API's
        own messages)."""
        kept = [
            line
            for line in self.log.read_text(errors="replace").splitlines()
            if not (line.startswith("INFO:") and '" ' in line and "HTTP/1.1" in line)
        ]
        return "\n".join(kept[-lines:])

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
        self.process = None
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None

    def __enter__(self) -> ServeProcess:
        self.start()
        return self

    def __exit__(self, *_: object) -> None:
        self.stop()

    def cpu_seconds(self) -> float:
        """User + system CPU time of the API process so far (its workers not included)."""
        assert self.process is not None
        fields = Path(f"/proc/{self.process.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

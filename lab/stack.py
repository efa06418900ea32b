"""Start, watch and stop the SITL and autopilot processes (orchestration for bench, demo, tests).

Children are started with ``sys.executable -m sitl`` / ``-m autopilot`` on free loopback ports
and are always cleaned up: :class:`Stack` is a context manager that terminates, then kills,
whatever is still running on exit, success, failure or Ctrl-C alike.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

from ground.vehicle import GroundError


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class StackError(GroundError):
    """A child process failed or did not finish in time."""


@dataclass
class StackConfig:
    """How to start the pair; ``*_args`` are appended to each command line."""

    sim_port: int = field(default_factory=free_udp_port)
    gcs_port: int | None = None
    monitor_port: int | None = None
    zenoh_port: int | None = None
    """Autopilot listens for Zenoh on tcp/127.0.0.1:<port>."""
    zenoh_connect: str | None = None
    """Autopilot connects to this Zenoh endpoint (a router). Neither set: no Zenoh session."""
    params_file: Path | None = None
    """Autopilot parameter file; None: a fresh one in a temporary directory."""
    transport: str = "udp"
    """``udp`` (default) or ``tcp`` for the simulator link."""
    sitl_args: Sequence[str] = ()
    autopilot_args: Sequence[str] = ()
    log_dir: Path | None = None


class Stack:
    """SITL + autopilot children on loopback."""

    def __init__(self, config: StackConfig) -> None:
        self.config = config
        self.sitl: subprocess.Popen[str] | None = None
        self.autopilot: subprocess.Popen[str] | None = None
        self._tmp = tempfile.TemporaryDirectory(prefix="depthpilot-stack-")
        self.params_file = config.params_file or Path(self._tmp.name) / "params.json"

    def __enter__(self) -> Stack:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def _spawn(self, module: str, args: Sequence[str], name: str) -> subprocess.Popen[str]:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        stderr: Any = subprocess.PIPE
        if self.config.log_dir is not None:
            self.config.log_dir.mkdir(parents=True, exist_ok=True)
            stderr = (self.config.log_dir / f"{name}.log").open("a")
        return subprocess.Popen([sys.executable, "-m", module, *args], stdout=subprocess.PIPE,
                                stderr=stderr, text=True, env=env)

    def start_autopilot(self) -> None:
        """Start (or restart) the autopilot."""
        scheme = "udpin" if self.config.transport == "udp" else "tcpin"
        args = ["--sim", f"{scheme}:127.0.0.1:{self.config.sim_port}"]
        if self.config.gcs_port is not None:
            args += ["--gcs", f"udpout:127.0.0.1:{self.config.gcs_port}"]
        args += ["--params-file", str(self.params_file)]
        if self.config.zenoh_port is not None:
            args += ["--listen", f"tcp/127.0.0.1:{self.config.zenoh_port}"]
        if self.config.zenoh_connect is not None:
            args += ["--connect", self.config.zenoh_connect]
        if self.config.zenoh_port is None and self.config.zenoh_connect is None:
            args += ["--no-zenoh"]
        self.autopilot = self._spawn("autopilot", [*args, *self.config.autopilot_args], "autopilot")

    def start_sitl(self) -> None:
        """Start (or restart) the simulator."""
        scheme = "udpout" if self.config.transport == "udp" else "tcp"
        args = ["--link", f"{scheme}:127.0.0.1:{self.config.sim_port}"]
        if self.config.monitor_port is not None:
            args += ["--monitor", f"udpout:127.0.0.1:{self.config.monitor_port}"]
        self.sitl = self._spawn("sitl", [*args, *self.config.sitl_args], "sitl")

    def start(self) -> None:
        self.start_autopilot()
        self.start_sitl()

    def wait_sitl(self, timeout_s: float) -> dict[str, Any]:
        """Wait for the simulator to finish its ``--duration``; return its JSON summary."""
        assert self.sitl is not None
        try:
            out, err = self.sitl.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise StackError(f"simulator did not finish within {timeout_s:.0f} s") from None
        if self.sitl.returncode != 0:
            raise StackError(f"simulator exited with {self.sitl.returncode}: {(err or '').strip()[-300:]}")
        lines = [line for line in out.splitlines() if line.startswith("{")]
        if not lines:
            raise StackError("simulator printed no summary")
        return dict(json.loads(lines[-1]))

    @staticmethod
    def _stop(proc: subprocess.Popen[str] | None, *, kill: bool = False, timeout_s: float = 5.0) -> None:
        if proc is None or proc.poll() is not None:
            return
        if kill:
            proc.kill()
        else:
            proc.terminate()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=timeout_s)

    def kill_sitl(self) -> None:
        """SIGKILL the simulator (fault injection)."""
        self._stop(self.sitl, kill=True)

    def kill_autopilot(self) -> None:
        """SIGKILL the autopilot (fault injection)."""
        self._stop(self.autopilot, kill=True)

    def close(self) -> None:
        """Stop everything still running (SIGTERM, then SIGKILL after 5 s)."""
        for proc in (self.sitl, self.autopilot):
            self._stop(proc)
        for proc in (self.sitl, self.autopilot):
            if proc is not None:
                for stream in (proc.stdout, proc.stderr):
                    if stream is not None:
                        with contextlib.suppress(OSError):
                            stream.close()
        self._tmp.cleanup()

"""The base install, for real: a fresh venv with ``pip install .`` and nothing else, then a flight.

    python -m tools.base_install_check        # .ci/run runs it after the tests

What a vehicle computer gets from ``pip install depthpilot``: this builds the wheel from a copy of
the checkout's tracked files (the checkout itself is not written to) into a new virtual
environment, no extras, and checks, in that environment, that

* none of the extras' modules is installed (scipy, matplotlib, Dask, pyarrow, filterpy), and the
  wheel holds no developer tool or test (``tools``, ``tests`` are not importable);
* ``depthpilot-sitl`` and ``depthpilot-autopilot`` fly in lockstep with a Zenoh peer, and the ground
  station's flight commands work against them: ``vehicles``, ``param get``, ``mission upload``,
  ``arm``, ``mission start``, ``log``, ``status --once``, then ``analyze --json`` of the log;
* a command that needs an extra (``campaign``, ``demo``, ``identify``, ``tune``) says so in one line and exits 1
  (``identify plan`` needs none).

Prints one line per check; exit 1 at the first failure. Its own processes run on free ports, with
their parameter files in the temporary directory.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import venv
from collections.abc import Callable, Sequence
from pathlib import Path

from depthpilot.extras import EXTRA_OF_MODULE
from harness.stack import Stack, StackConfig, free_tcp_port

ROOT = Path(__file__).resolve().parent.parent


class BaseInstallError(RuntimeError):
    """A check of the base install failed (the message says which and why)."""


def _run(argv: Sequence[str], *, cwd: Path = ROOT, timeout_s: float = 120.0
         ) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(argv), capture_output=True, text=True, timeout=timeout_s, check=False, cwd=cwd)


def _ok(proc: subprocess.CompletedProcess[str], what: str) -> str:
    if proc.returncode != 0:
        raise BaseInstallError(f"{what}: exit {proc.returncode}: {proc.stderr.strip()[-500:]}")
    return proc.stdout


def check(work: Path, say: Callable[[str], None] = print) -> None:
    env_dir = work / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = str(env_dir / "bin" / "python")
    _ok(_run([py, "-m", "pip", "install", "--quiet", "--upgrade", "pip"], timeout_s=300), "pip upgrade")
    source = work / "source"  # the tracked files: building writes build/ and *.egg-info beside them
    for name in _ok(_run(["git", "ls-files", "-z"]), "git ls-files").split("\0"):
        if name and (ROOT / name).is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, source / name)
    _ok(_run([py, "-m", "pip", "install", "--quiet", str(source)], cwd=work, timeout_s=900), "pip install .")
    say("installed the base package (no extras) into a fresh venv")

    probe = ("import importlib.util, json; print(json.dumps({m: importlib.util.find_spec(m) is not None "
             f"for m in {sorted({*EXTRA_OF_MODULE, 'tools', 'tests'})!r}}}))")
    found = json.loads(_ok(_run([py, "-c", probe], cwd=work), "probe"))
    present = sorted(m for m, here in found.items() if here)
    if present:
        raise BaseInstallError(f"the base install has {present}")
    say(f"absent: {', '.join(sorted({*EXTRA_OF_MODULE, 'tools', 'tests'}))}")

    bin_dir = env_dir / "bin"
    port = free_tcp_port()
    connect = ("--connect", f"tcp/127.0.0.1:{port}", "--timeout", "20")
    cfg = StackConfig(zenoh_port=port, params_file=work / "params-1.json", python=py,
                      sitl_args=("--preset", "tuned", "--speed", "2"), autopilot_args=("--preset", "tuned"))
    tlog = work / "flight.tlog"
    mission = ROOT / "depthpilot" / "presets" / "demo-mission.toml"

    def ground(*argv: str) -> str:
        return _ok(_run([str(bin_dir / "depthpilot-ground"), *argv, *connect], cwd=work), f"ground {argv[0]}")

    with Stack(cfg) as stack:
        stack.start()
        if "1" not in ground("vehicles"):
            raise BaseInstallError("vehicles: sysid 1 not listed")
        if ground("param", "get", "SMC_K").split() != ["SMC_K", "101"]:
            raise BaseInstallError("param get SMC_K: not the tuned preset's 101")
        ground("mission", "upload", str(mission))
        ground("arm")
        ground("mission", "start")
        ground("log", str(tlog), "--duration", "2")
        if "AUTO" not in ground("status", "--once"):
            raise BaseInstallError("status: the vehicle is not flying the mission (AUTO)")
        for name, child in (("autopilot", stack.autopilot), ("sitl", stack.sitl)):
            if child is None or child.poll() is not None:
                raise BaseInstallError(f"{name} exited: {stack.output(child)[1][-500:]}")
    say("sitl + autopilot flew; vehicles, param get, mission upload/start, arm, log, status answered")
    (report,) = json.loads(_ok(_run([str(bin_dir / "depthpilot-ground"), "analyze", str(tlog), "--json"],
                                    cwd=work), "analyze"))
    if not report["samples"] > 50:
        raise BaseInstallError(f"analyze: {report['samples']} samples in the log")
    say(f"analyze --json: {report['samples']} samples, RMSE {report['rmse_m']:.4f} m")

    plan = work / "plan.toml"
    _ok(_run([str(bin_dir / "depthpilot-ground"), "identify", "plan", "--vehicle", "bluerov2", "--out",
              str(plan)], cwd=work), "identify plan")
    if "[mission]" not in plan.read_text():
        raise BaseInstallError("identify plan wrote no mission")
    say("identify plan: the excitation mission, without any extra")

    for argv, extra in ((("campaign", str(ROOT / "campaigns" / "robustness.toml"), "--out", str(work / "c")),
                         "campaign"), (("demo", "--out", str(work / "d")), "plots"),
                        (("identify", str(tlog), "--out", str(work / "v.toml")), "identify"),
                        (("tune", str(ROOT / "campaigns" / "tune-paper" / "smc.toml"), "--out",
                          str(work / "t")), "tune")):
        proc = _run([str(bin_dir / "depthpilot-ground"), *argv], cwd=work)
        lines = proc.stderr.strip().splitlines()
        if proc.returncode != 1 or len(lines) != 1 or f"depthpilot[{extra}]" not in lines[0]:
            raise BaseInstallError(f"{argv[0]} without its extra: exit {proc.returncode}, said {proc.stderr!r}")
        say(f"{argv[0]}: {lines[0]}")


def main() -> int:
    with tempfile.TemporaryDirectory(prefix="depthpilot-base-") as tmp:
        try:
            check(Path(tmp), lambda text: print(f"base install: {text}", flush=True))
        except BaseInstallError as exc:
            print(f"base install: FAILED: {exc}", file=sys.stderr)
            return 1
    print("base install: ok")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``campaign replay DIR --run ARM/SAMPLE``: re-fly one stored run and write its tlog.

In process (default) the run is flown again by the same code the worker ran, and the tlog is
written from its steps with the autopilot's own telemetry encoder ('ctrl' every control step,
HEARTBEAT, SYS_STATUS...) and the simulator's 'sim_truth' array, so ``analyze`` reads it like any
flight; the metrics recomputed from the replay equal the stored row bit for bit (checked and
reported). With ``--stack`` the SITL and autopilot processes fly it in lockstep from the run's
exact configs (``--config`` files written next to the log) and the ground station records it
over Zenoh.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from campaign.configs import dumps_toml, to_mapping
from campaign.runner import METRICS, RunTask, fly, make_plan, metrics
from campaign.spec import CampaignSpec, spec_from_toml
from campaign.store import META_NAME, RUNS, SPEC_NAME, CampaignStore, columns
from depthpilot.config import ConfigError
from harness.tlog_sink import TlogSink

STACK_REL_TOL = 1e-3
STACK_ABS_TOL = 1e-4
"""How close a ``--stack`` replay's metrics must come to the stored ones (its log is float32)."""



@dataclass(frozen=True, slots=True)
class Replayed:
    """A replayed run: its tlog, the stored row and the metrics flown again."""

    tlog: Path
    stored: dict[str, Any]
    replayed: dict[str, float]

    @property
    def identical(self) -> bool:
        """Every metric equal to the stored one (NaN equal to NaN)."""
        return all(_same(self.stored[m], self.replayed[m]) for m in METRICS)

    def agrees(self, rel: float = STACK_REL_TOL, abs_: float = STACK_ABS_TOL) -> bool:
        """Every metric within ``rel`` (relative) or ``abs_`` of the stored one, NaN where it is NaN:
        what a stack replay can promise, its log carrying float32."""
        return all(_same(a, b) or (math.isfinite(a) and math.isfinite(b) and math.isclose(
            a, b, rel_tol=rel, abs_tol=abs_)) for a, b in ((self.stored[m], self.replayed[m]) for m in METRICS))


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def load_campaign(out_dir: Path) -> CampaignSpec:
    """The SPEC stored in a campaign directory (a mission file resolved where the SPEC was)."""
    spec_file = out_dir / SPEC_NAME
    if not spec_file.is_file():
        raise ConfigError(f"{out_dir}: not a campaign directory (no {SPEC_NAME})")
    meta_file = out_dir / META_NAME
    base = out_dir
    if meta_file.is_file():
        base = Path(json.loads(meta_file.read_text()).get("spec_dir", str(out_dir)))
    return spec_from_toml(spec_file.read_text(), base, str(spec_file))


def _task(spec: CampaignSpec, run: str) -> RunTask:
    arm_name, sep, sample_text = run.rpartition("/")
    if not sep or not sample_text.isdigit():
        raise ConfigError(f"--run {run!r}: expected ARM/SAMPLE, e.g. {spec.arms[0].name}/0")
    arm = spec.arm(arm_name)
    sample = int(sample_text)
    if sample >= spec.settings.runs:
        raise ConfigError(f"--run {run!r}: sample {sample} >= runs ({spec.settings.runs})")
    values = spec.samples()[sample]
    return RunTask(spec.arms.index(arm), sample, spec.run_seed(sample), tuple(float(v) for v in values),
                   spec.sensor_seed(sample))


def _stored_row(out_dir: Path, spec: CampaignSpec, arm: str, sample: int) -> dict[str, Any]:
    store = CampaignStore(out_dir, spec)
    table = store.read_parts() if not (out_dir / RUNS).is_file() else store.merge()
    cols = columns(table)
    hit = np.flatnonzero((cols["arm"] == arm) & (cols["sample"] == sample))
    if hit.size == 0:
        raise ConfigError(f"{out_dir}: run {arm}/{sample} has not been flown yet (--resume the campaign)")
    return {k: (v[hit[0]].item() if hasattr(v[hit[0]], "item") else v[hit[0]]) for k, v in cols.items()}


def replay(out_dir: Path, run: str, tlog: Path | None = None, *, stack: bool = False) -> Replayed:
    """Re-fly ``run`` (ARM/SAMPLE) of the campaign in ``out_dir`` and write its tlog (default
    ``DIR/replay/<arm>_<sample>[_stack].tlog``)."""
    spec = load_campaign(out_dir)
    task = _task(spec, run)
    plan = make_plan(spec)
    arm = plan.arms[task.arm]
    stored = _stored_row(out_dir, spec, arm.name, task.sample)
    if tlog is None:
        (out_dir / "replay").mkdir(exist_ok=True)
        tlog = out_dir / "replay" / f"{arm.name}_{task.sample}{'_stack' if stack else ''}.tlog"
    if stack:
        return _replay_stack(spec, plan, task, stored, tlog)
    sink = TlogSink(tlog, arm.autopilot.control_rate_hz)
    try:
        record = fly(plan, task, on_step=sink)[0]
    finally:
        sink.close()
    with np.errstate(all="ignore"):
        again = metrics(record, spec.settings)
    return Replayed(tlog, stored, again)


def _replay_stack(spec: CampaignSpec, plan: Any, task: RunTask, stored: dict[str, Any], tlog: Path) -> Replayed:
    from campaign.runner import flown_configs
    from paper.stack import fly_configs

    arm = plan.arms[task.arm]
    sitl, ap, _ = flown_configs(arm, plan.factor_names, task.values, task.seed, task.sensor_seed)
    config = tlog.with_suffix(".toml")
    config.write_text(dumps_toml({"sitl": to_mapping(sitl), "autopilot": to_mapping(ap)}))
    record = fly_configs(config, ap, plan.mission, spec.settings.duration_s, tlog,
                         mission_is_paper=spec.mission_path is None)
    with np.errstate(all="ignore"):
        again = metrics(record, spec.settings)
    return Replayed(tlog, stored, again)

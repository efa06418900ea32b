"""Run a tuning study: Optuna asks, the Dask engine flies each trial's campaign, Optuna is told.

Layout of DIR::

    spec.toml            the SPEC's text (--resume needs the same)
    study.db             Optuna's SQLite storage (optuna-dashboard sqlite:///DIR/study.db)
    trials/trial-N.parquet   every run of trial N (the campaign's row schema)
    heldout/             the held-out campaign: start against winner (campaign directory and report)
    params.json          the winner, loadable with depthpilot-autopilot --params-file
    params.parm          the same as NAME VALUE lines (MAVProxy ``param load``, depthpilot-ground param load)
    report.md, *.png

Deterministic: a trial's rows do not depend on the worker count (campaign/engine.py), its value is
a function of its rows, and trial n's sampler is seeded from (seed, n), so the same SPEC asks the
same parameters on any cluster, and a resumed study the same as an uninterrupted one: a trial cut
by Ctrl-C (left RUNNING in the storage) is flown again with its parameters before the next is asked.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from campaign.engine import EngineOptions, batch_size, dask_client, fly_tasks, run_campaign, worker_count
from campaign.runner import make_plan, tasks_of
from campaign.spec import spec_from_toml
from depthpilot.config import ConfigError
from tune.objective import TrialScore, score_rows
from tune.spec import SamplerKind, TuneSpec

STUDY_NAME = "depthpilot-tune"
SPEC_NAME = "spec.toml"
DB_NAME = "study.db"
TRIALS = "trials"
HELDOUT = "heldout"


@dataclass(frozen=True, slots=True)
class TrialDone:
    """Reported after each trial."""

    number: int
    values: dict[str, float]
    score: TrialScore | None
    refused: str
    best_value: float
    complete: int
    total: int
    wall_s: float


@dataclass(frozen=True, slots=True)
class TuneRun:
    """What one invocation did."""

    trials_flown: int
    runs_flown: int
    wall_s: float
    """Trials only (not the held-out campaign)."""
    workers: int
    best_number: int | None
    heldout_dir: Path | None


def storage_url(out_dir: Path) -> str:
    return f"sqlite:///{(out_dir / DB_NAME).resolve()}"


def _quiet_optuna() -> Any:
    import optuna

    optuna.logging.set_verbosity(logging.WARNING)
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    return optuna


def trial_seed(seed: int, number: int) -> int:
    """The sampler seed of trial ``number`` (independent of how the study was interrupted)."""
    return int(np.random.SeedSequence([seed, number]).generate_state(1, np.uint32)[0])


def make_sampler(spec: TuneSpec, number: int) -> Any:
    """Trial ``number``'s sampler: TPE (multivariate, constraints passed on) or CMA-ES from the start."""
    optuna = _quiet_optuna()
    s = spec.settings
    seed = trial_seed(s.seed, number)
    if s.sampler is SamplerKind.CMAES:
        return optuna.samplers.CmaEsSampler(seed=seed, n_startup_trials=1)  # the start is trial 0
    # Constraints reach TPE through Trial.set_constraint (_tell); CMA-ES sees them in the value only.
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=s.startup_trials, multivariate=True,
                                      constant_liar=False)


def distributions(spec: TuneSpec) -> dict[str, Any]:
    optuna = _quiet_optuna()
    d = optuna.distributions
    return {p.name: (d.IntDistribution(int(p.lo), int(p.hi), log=p.log) if p.integer
                     else d.FloatDistribution(p.lo, p.hi, log=p.log)) for p in spec.params}


def suggest_all(trial: Any, dists: Mapping[str, Any]) -> Any:
    """``trial`` with every searched parameter suggested (Optuna's public suggest API)."""
    for name, d in dists.items():
        if d.__class__.__name__ == "IntDistribution":
            trial.suggest_int(name, d.low, d.high, log=d.log)
        else:
            trial.suggest_float(name, d.low, d.high, log=d.log)
    return trial


def check_dir(out_dir: Path, spec: TuneSpec, *, resume: bool) -> None:
    """Refuse (ConfigError) a directory that is not this study's when resuming, or not empty when not."""
    spec_file = out_dir / SPEC_NAME
    if spec_file.exists():
        if not resume:
            raise ConfigError(f"{out_dir} already holds a study: --resume to continue it, or choose another "
                              "--out")
        if spec_file.read_text() != spec.text:
            raise ConfigError(f"{out_dir}: its {SPEC_NAME} differs from this SPEC; --resume needs the same "
                              "SPEC (raise the budget with --trials)")
    elif out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise ConfigError(f"{out_dir} exists and is not a tuning directory")
    elif resume:
        raise ConfigError(f"{out_dir}: no study to resume")


def _write_trial_rows(out_dir: Path, spec: TuneSpec, number: int, rows: list[dict[str, Any]]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from campaign.store import schema

    path = out_dir / TRIALS / f"trial-{number:05d}.parquet"
    tmp = path.with_suffix(".tmp")
    pq.write_table(pa.Table.from_pylist(rows, schema=schema([f.name for f in spec.campaign.factors])), tmp)
    os.replace(tmp, path)


def evaluate(client: Any, spec: TuneSpec, values: Mapping[str, float], workers: int
             ) -> tuple[list[dict[str, Any]], TrialScore | None, str]:
    """Fly one trial: its rows (sample order), score, and why it was refused ('' if it flew)."""
    cspec = spec.trial_spec(values)
    try:
        plan = make_plan(cspec)
    except ConfigError as exc:
        return [], None, str(exc)
    tasks = tasks_of(cspec)
    rows: list[dict[str, Any]] = []
    fly_tasks(client, plan, tasks, batch_size(len(tasks), workers, cspec.settings.batch_size), rows.extend)
    rows.sort(key=lambda r: r["sample"])
    return rows, score_rows(rows, spec.objective, spec.constraints), ""


def _tell(study: Any, trial: Any, spec: TuneSpec, rows: list[dict[str, Any]], score: TrialScore | None,
          refused: str, wall_s: float, out_dir: Path) -> None:
    runs = spec.campaign.settings.runs
    if score is None:  # refused: every run counts as failed, no constraint can hold
        value = spec.objective.failure_penalty + spec.objective.constraint_penalty * len(spec.constraints)
        attrs: dict[str, Any] = {"score": spec.objective.failure_penalty, "runs": runs, "failed": runs,
                                 "constraint_values": [c.max_value for c in spec.constraints],
                                 "feasible": False, "refused": refused[:500]}
    else:
        _write_trial_rows(out_dir, spec, trial.number, rows)
        value = score.value
        attrs = {"score": score.score, "runs": score.runs, "failed": score.failed,
                 "constraint_values": list(score.constraint_values), "feasible": score.feasible, "refused": ""}
        if rows:
            attrs["sim_s"] = runs * spec.campaign.settings.duration_s
    attrs["wall_s"] = wall_s
    for k, v in attrs.items():
        trial.set_user_attr(k, v)
    if spec.settings.sampler is SamplerKind.TPE:  # CMA-ES ignores them (the value carries the penalty)
        for i, v in enumerate(attrs["constraint_values"]):
            trial.set_constraint(f"c{i}", float(v))
    study.tell(trial, value)


def best_trial(study: Any) -> Any | None:
    """The feasible, flown trial with the lowest value (ties: the earliest); None if there is none."""
    optuna = _quiet_optuna()
    done = [t for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
            if t.user_attrs.get("feasible") and not t.user_attrs.get("refused")
            and t.user_attrs.get("failed", 0) < t.user_attrs.get("runs", 1)]
    if not done:
        return None
    return min(done, key=lambda t: (t.value, t.number))


def run_tune(spec: TuneSpec, out_dir: Path, options: EngineOptions, *, trials: int | None = None,
             resume: bool = False, heldout: bool = True,
             on_trial: Callable[[TrialDone], None] | None = None,
             on_start: Callable[[int, int, int], None] | None = None,
             on_heldout: Callable[[str], None] | None = None) -> TuneRun:
    """Run (or continue) the study in ``out_dir`` to ``trials`` complete trials (default: the SPEC's),
    then fly the held-out campaign. Ctrl-C is re-raised as ``KeyboardInterrupt`` with every finished
    trial stored; the one in flight is flown again by ``--resume``."""
    optuna = _quiet_optuna()
    budget = trials if trials is not None else spec.settings.trials
    if budget < 1:
        raise ConfigError("--trials must be >= 1")
    check_dir(out_dir, spec, resume=resume)
    start_plan = make_plan(spec.trial_spec(spec.start()))  # the start must fly (refused before writing)
    calibration = _calibrate(start_plan, spec)
    flown_trials = flown_runs = 0
    t0 = time.perf_counter()
    with dask_client(options) as client:
        workers = worker_count(client)
        (out_dir / TRIALS).mkdir(parents=True, exist_ok=True)
        if not (out_dir / SPEC_NAME).exists():
            (out_dir / SPEC_NAME).write_text(spec.text)
        study = optuna.create_study(storage=storage_url(out_dir), study_name=STUDY_NAME, direction="minimize",
                                    load_if_exists=True)
        study.set_user_attr(f"calibration_{len(study.user_attrs)}", calibration)
        if not study.trials:
            study.set_user_attr("arm", spec.name)
            study.enqueue_trial(spec.start(), user_attrs={"role": "start"})
        state = optuna.trial.TrialState
        dists = distributions(spec)

        def complete() -> int:
            return len(study.get_trials(deepcopy=False, states=(state.COMPLETE,)))

        if on_start is not None:
            on_start(complete(), budget, workers)

        def fly(trial: Any) -> None:
            nonlocal flown_trials, flown_runs
            t1 = time.perf_counter()
            values = dict(trial.params)
            rows, score, refused = evaluate(client, spec, values, workers)
            wall = time.perf_counter() - t1
            _tell(study, trial, spec, rows, score, refused, wall, out_dir)
            number = trial.number
            flown_trials += 1
            flown_runs += len(rows)
            if on_trial is not None:
                best = best_trial(study)
                on_trial(TrialDone(number, values, score, refused, best.value if best else math.nan, complete(),
                                   budget, wall))

        for t in study.get_trials(deepcopy=False, states=(state.RUNNING,)):  # cut by Ctrl-C: fly it again
            # Its sampler, then every parameter suggested: those stored come back, those Ctrl-C cut
            # before they were stored are sampled as the uninterrupted study would have.
            study.sampler = make_sampler(spec, t.number)
            fly(suggest_all(optuna.trial.Trial(study, t._trial_id), dists))
        while complete() < budget:
            study.sampler = make_sampler(spec, len(study.trials))
            fly(suggest_all(study.ask(), dists))
        wall_s = time.perf_counter() - t0
        best = best_trial(study)
        held_dir = None
        if heldout and best is not None:
            held_dir = out_dir / HELDOUT
            held = heldout_campaign(spec, best.params)
            if (held_dir / "spec.toml").exists() and (held_dir / "spec.toml").read_text() != held.text:
                import shutil

                shutil.rmtree(held_dir)  # a longer study found another winner: fly the new pair
            if on_heldout is not None:
                on_heldout(f"held-out: {held.settings.runs} samples x 2 arms (start, trial {best.number})")
            run_campaign(held, held_dir, options, resume=held_dir.exists(), client=client)
    return TuneRun(flown_trials, flown_runs, wall_s, workers, best.number if best else None, held_dir)


def _calibrate(plan: Any, spec: TuneSpec, runs: int = 2) -> dict[str, float]:
    """The in-process speed of this machine, now: ``runs`` runs of the start flown one at a time in
    the driver (runs/s on one core), the yardstick of the study's runs/s per core (timings differ
    2-3x between hosts of the same kind; their ratio, the parallel efficiency, carries over)."""
    from campaign.runner import run_one

    tasks = tasks_of(spec.trial_spec(spec.start()))[:runs]
    t0 = time.perf_counter()
    for task in tasks:
        run_one(plan, task)
    wall = time.perf_counter() - t0
    return {"runs": float(len(tasks)), "wall_s": wall,
            "runs_per_s": len(tasks) / wall if wall > 0 else math.nan}


# -- the held-out campaign, as a SPEC a user can fly again -------------------------------------------

def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML for {v!r}")


def to_toml(doc: Mapping[str, Any]) -> str:
    """Tables of scalars and inline values, and arrays of tables (the shape of a campaign SPEC)."""
    lines: list[str] = []
    for key, value in doc.items():
        tables = value if isinstance(value, list) else [value]
        for table in tables:
            lines.append(f"[[{key}]]" if isinstance(value, list) else f"[{key}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in table.items()]
            lines.append("")
    return "\n".join(lines)


def heldout_campaign(spec: TuneSpec, best: Mapping[str, float]) -> Any:
    """The held-out campaign SPEC: start and winner, the training distribution, the held-out seeds.
    Written with absolute mission and vehicle paths: ``campaign DIR/heldout/spec.toml`` flies it again."""
    import tomllib

    held = spec.heldout_spec(spec.start(), dict(best))
    doc = tomllib.loads(spec.text)
    camp = dict(doc["campaign"])
    camp.pop("seed_pairs", None)
    camp["runs"], camp["seed"] = held.settings.runs, held.settings.seed
    if spec.campaign.mission_path is not None:
        camp["mission"] = str(spec.campaign.mission_path.resolve())
    arms = []
    for a in held.arms:
        t: dict[str, Any] = {"name": a.name, "preset": a.preset, "controller": a.controller}
        for key in ("estimator", "vehicle", "model_vehicle"):
            if getattr(a, key) is not None:
                t[key] = getattr(a, key)
        t["params"] = {k: v for k, v in a.params}
        arms.append(t)
    text = (f"# Held-out campaign of the study {spec.name}: its start against its winner, on samples the study "
            "never flew\n\n" + to_toml({"campaign": camp, "arm": arms, "factors": doc.get("factors", {})}))
    return spec_from_toml(text, spec.campaign.base_dir, "heldout spec")

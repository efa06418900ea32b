"""Hidden-truth validation of ``depthpilot-ground identify`` (docs/identification.md, "Validation").

For N vehicles drawn at random around the BlueROV2 and around the paper's AUV (mass, added mass,
both drags, buoyancy, thruster gain and up/down asymmetry, thruster lag, sensor delay), fly the
excitation plan in process (the autopilot and simulator cores, bit-identical to the processes in
lockstep), write its tlog, identify from the tlog alone against the *base* vehicle, and compare
with the truth in the anchor's unit (forces divided by the true down-thrust gain). Then fly the
demo mission (held out: not the plan) with the true and with the identified vehicle under the
same autopilot and report the RMSE between their depth responses.

    python -m tools.identify_validate --vehicles 30 --out /tmp/ident.json [--disturbance-n 1.0] [--workers 2]

Calm water by default (no disturbance force: a pool); ``--disturbance-n`` adds the presets'
random force (piecewise constant every 0.1 s) of that amplitude for the whole flight,
``--current-sigma-n`` a slow current (a tether pulled by it: 30 s correlation) of that sigma.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

FAMILIES = ("bluerov2", "paper-auv")


def draw(family: str, seed: int) -> tuple[Any, dict[str, float]]:
    """A vehicle around ``family`` and its truth in the anchor's unit."""
    from depthpilot.vehicle import load_vehicle

    rng = np.random.default_rng([seed, 23, FAMILIES.index(family)])
    base = load_vehicle(family)
    h, t, s = base.hull, base.thrusters, base.sensor
    gain_down = float(rng.uniform(0.8, 1.2))
    gain_up = gain_down * float(rng.uniform(0.9, 1.1))
    tau = float(rng.uniform(0.01, 0.1))
    delay = float(rng.integers(0, 3)) / s.rate_hz
    if family == "bluerov2":
        hull = dataclasses.replace(
            h,
            mass_kg=h.mass_kg * rng.uniform(0.8, 1.2),
            added_mass_kg=h.added_mass_kg * rng.uniform(0.7, 1.3),
            linear_damping_kg_s=h.linear_damping_kg_s * rng.uniform(0.6, 1.6),
            quadratic_damping_kg_m=h.quadratic_damping_kg_m * rng.uniform(0.6, 1.6),
            displaced_volume_m3=None,
            net_buoyancy_n=float(rng.uniform(-3.0, 8.0)),
        )
    else:
        hull = dataclasses.replace(
            h,
            mass_kg=h.mass_kg * rng.uniform(0.8, 1.2),
            linear_damping_kg_s=float(rng.uniform(0.0, 20.0)),
            quadratic_damping_kg_m=h.quadratic_damping_kg_m * rng.uniform(0.6, 1.6),
            net_buoyancy_n=float(rng.uniform(-5.0, 5.0)),
            mass_variation=0.0,
            drag_variation=0.0,
        )
    thr = dataclasses.replace(t, gain_down=gain_down, gain_up=gain_up, time_constant_s=tau)
    sen = dataclasses.replace(s, delay_s=delay)
    truth_vehicle = dataclasses.replace(
        base, name=f"{family}-truth-{seed}", hull=hull, thrusters=thr, sensor=sen
    )
    b = hull.net_buoyancy_in(1025.0)
    lsb = 0.0
    if s.kind.value != "gaussian":
        from depthpilot.sensors import sheet

        lsb = sheet(s.kind.value).output_lsb_pa / (1025.0 * 9.80665)
    truth = {
        "mass_kg": (hull.mass_kg + hull.added_mass_kg) / gain_down,
        "linear_damping_kg_s": hull.linear_damping_kg_s / gain_down,
        "quadratic_damping_kg_m": hull.quadratic_damping_kg_m / gain_down,
        "net_buoyancy_n": b / gain_down,
        "gain_up": gain_up / gain_down,
        "time_constant_s": tau,
        "delay_s": delay,
        "latency_s": tau + delay,
        "noise_m": math.sqrt(sen.noise_m(1025.0) ** 2 + lsb * lsb / 12.0),
    }
    return truth_vehicle, truth


def _preset(
    family: str,
    vehicle: Any,
    disturbance_n: float,
    plan_speed: float | None,
    model_vehicle: Any = None,
    current_sigma_n: float = 0.0,
) -> Any:
    from harness.presets import load_preset

    pre = load_preset(
        "bluerov2" if family == "bluerov2" else "tuned", vehicle=vehicle, model_vehicle=model_vehicle
    )
    # The vehicle file's own sensor noise (the presets zero it and set it per scenario).
    sitl = dataclasses.replace(
        pre.sitl,
        disturbance=dataclasses.replace(
            pre.sitl.disturbance,
            amplitude_n=disturbance_n,
            start_s=0.0,
            stop_s=1e9,
            slow_sigma_n=current_sigma_n,
        ),
        sensor=dataclasses.replace(pre.sitl.sensor, noise_depth_m=vehicle.sensor.noise_depth_m),
    )
    ap = pre.autopilot
    if plan_speed is not None:  # the plan's recommended trajectory limits (identify/plan.py)
        from identify.plan import PLAN_ACCEL_M_S2

        ap = dataclasses.replace(
            ap,
            trajectory=dataclasses.replace(
                ap.trajectory,
                max_accel_m_s2=PLAN_ACCEL_M_S2,
                max_descent_rate_m_s=max(plan_speed, 0.05),
                max_ascent_rate_m_s=max(plan_speed, 0.05),
            ),
        )
    return dataclasses.replace(pre, sitl=sitl, autopilot=ap)


def _mission(text: str) -> Any:
    from autopilot.supervisor import Mission
    from depthpilot.missions import decode_items
    from ground.mission_files import loads_toml

    return Mission.from_legs(decode_items(loads_toml(text), math.inf))


def one(job: tuple[str, int, float, float]) -> dict[str, Any]:
    """Fly, identify and predict one drawn vehicle."""
    from depthpilot.vehicle import load_vehicle
    from harness.inprocess import run_inprocess
    from harness.tlog_sink import TlogSink
    from identify.cli import read_series
    from identify.core import Options, base_start, identify
    from identify.plan import duration_s, mission_toml, plan, top_speed_m_s
    from identify.result import NotIdentifiableError

    family, seed, disturbance_n, current_sigma_n = job
    truth_vehicle, truth = draw(family, seed)
    base = load_vehicle(family)
    legs = plan(base)
    pre = _preset(
        family, truth_vehicle, disturbance_n, top_speed_m_s(base), current_sigma_n=current_sigma_n
    )
    out: dict[str, Any] = {
        "family": family,
        "seed": seed,
        "disturbance_n": disturbance_n,
        "current_sigma_n": current_sigma_n,
        "truth": truth,
        "methods": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        tlog = Path(tmp) / "plan.tlog"
        sink = TlogSink(tlog, pre.autopilot.control_rate_hz)
        run_inprocess(
            pre.sitl,
            pre.autopilot,
            _mission(mission_toml(legs, base, max_depth_m=10.0)),
            duration_s(legs),
            on_step=sink,
        )
        sink.close()
        series = read_series([str(tlog)], sysid=None, water_density_kg_m3=1025.0, servos=(5, 6))
        min_depth = max(0.5, 2.0 * base.hull.height_m)
        noise_hint = max(base.sensor.noise_m(1025.0), 0.002)
        fitted = None
        for method in ("output-error", "equation-error"):
            try:
                r = identify(
                    series,
                    base.thrusters.thrust_map(),
                    base_start(base, 1025.0),
                    Options(min_depth_m=min_depth, method=method),
                    noise_hint_m=noise_hint,
                    anchor="down=1",
                )
            except NotIdentifiableError as exc:
                out["methods"][method] = {"refused": str(exc)}
                continue
            out["methods"][method] = {
                "seconds": r.seconds,
                "estimates": {k: e.as_dict() for k, e in r.estimates.items()},
            }
            if method == "output-error":
                fitted = r
        if fitted is not None:
            out.update(heldout(family, seed, disturbance_n, truth_vehicle, fitted, current_sigma_n))
    return out


def heldout(
    family: str,
    seed: int,
    disturbance_n: float,
    truth_vehicle: Any,
    fitted: Any,
    current_sigma_n: float = 0.0,
) -> dict[str, float]:
    """The demo mission (held out: not the plan) flown by the true and by the identified vehicle
    (its vehicle file), with the same autopilot, whose model is the identified file (what a user
    flies: no autopilot knows the true thrust gain), same sensor noise: the RMSE between the true
    depths."""
    from importlib import resources

    from depthpilot.vehicle import load_vehicle
    from harness.inprocess import run_inprocess
    from identify.vehicle_file import check_vehicle_toml, vehicle_toml

    base = load_vehicle(family)
    ident = check_vehicle_toml(
        vehicle_toml(base, fitted, water_density_kg_m3=1025.0, name="ident", date="-"), "ident"
    )
    demo = _mission((resources.files("depthpilot") / "presets" / "demo-mission.toml").read_text())
    runs = []
    for v in (truth_vehicle, ident):
        p = _preset(family, v, disturbance_n, None, model_vehicle=ident, current_sigma_n=current_sigma_n)
        p = dataclasses.replace(
            p, sitl=dataclasses.replace(p.sitl, sensor=dataclasses.replace(p.sitl.sensor, seed=seed + 1000))
        )
        runs.append(run_inprocess(p.sitl, p.autopilot, demo, 90.0).depth_true_m)
    return {
        "heldout_rmse_m": float(np.sqrt(np.mean((runs[0] - runs[1]) ** 2))),
        "heldout_span_m": float(np.ptp(runs[0])),
    }


def _reheldout(row: dict[str, Any]) -> dict[str, Any]:
    """:func:`heldout` again from a stored row's output-error estimates (no flight, no fit)."""
    from identify.result import Estimate, Identification

    oe = row["methods"].get("output-error", {})
    if "estimates" not in oe:
        return row
    est = {k: Estimate(v["value"], v["se"]) for k, v in oe["estimates"].items()}
    fitted = Identification(
        method="output-error",
        estimates=est,
        covariance=[],
        uncertainty="stored",
        samples=0,
        segments=0,
        duration_s=0.0,
        residual_rms_m=0.0,
        outliers=0,
        sources=(),
        seconds=0.0,
        anchor="down=1",
    )
    truth_vehicle, _ = draw(row["family"], row["seed"])
    return {
        **row,
        **heldout(
            row["family"],
            row["seed"],
            row.get("disturbance_n", 0.0),
            truth_vehicle,
            fitted,
            row.get("current_sigma_n", 0.0),
        ),
    }


def summarize(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Per family, method and parameter: median and 90th percentile of the relative error, coverage."""
    out: dict[str, Any] = {}
    for family in FAMILIES:
        rows = [r for r in results if r["family"] == family]
        fam: dict[str, Any] = {"vehicles": len(rows)}
        for method in ("output-error", "equation-error"):
            ok = [r for r in rows if "estimates" in r["methods"].get(method, {})]
            per: dict[str, Any] = {
                "identified": len(ok),
                "refused": [
                    r["methods"][method]["refused"]
                    for r in rows
                    if "refused" in r["methods"].get(method, {})
                ],
            }
            for name in (
                "mass_kg",
                "linear_damping_kg_s",
                "quadratic_damping_kg_m",
                "net_buoyancy_n",
                "gain_up",
                "time_constant_s",
                "delay_s",
                "latency_s",
                "noise_m",
            ):
                errs, covered, counted = [], 0, 0
                for r in ok:
                    e, tv = r["methods"][method]["estimates"][name], r["truth"][name]
                    scale = (
                        abs(tv)
                        if name not in ("net_buoyancy_n", "time_constant_s", "delay_s", "latency_s")
                        else 1.0
                    )
                    errs.append(abs(e["value"] - tv) / scale if scale else math.nan)
                    if math.isfinite(e["se"]):
                        counted += 1
                        covered += e["low"] <= tv <= e["high"]
                per[name] = {
                    "median_error": statistics.median(errs) if errs else math.nan,
                    "p90_error": float(np.percentile(errs, 90)) if errs else math.nan,
                    "error_unit": "relative"
                    if name not in ("net_buoyancy_n", "time_constant_s", "delay_s", "latency_s")
                    else ("N" if name == "net_buoyancy_n" else "s"),
                    "coverage": covered / counted if counted else math.nan,
                    "covered": covered,
                    "counted": counted,
                }
            per["seconds_median"] = (
                statistics.median([r["methods"][method]["seconds"] for r in ok]) if ok else math.nan
            )
            fam[method] = per
        held = [r["heldout_rmse_m"] for r in rows if "heldout_rmse_m" in r]
        fam["heldout_rmse_m"] = {
            "median": statistics.median(held) if held else math.nan,
            "max": max(held) if held else math.nan,
            "n": len(held),
        }
        out[family] = fam
    return out


NAMES = (
    "mass_kg",
    "linear_damping_kg_s",
    "quadratic_damping_kg_m",
    "net_buoyancy_n",
    "gain_up",
    "time_constant_s",
    "delay_s",
    "latency_s",
    "noise_m",
)


def markdown(summary: dict[str, Any]) -> str:
    """The summary as the tables docs/identification.md quotes."""
    lines = []
    for family, fam in summary.items():
        lines += [
            f"**{family}** ({fam['vehicles']} vehicles; held-out demo mission, true vs identified "
            f"vehicle: depth RMSE median {fam['heldout_rmse_m']['median'] * 1e3:.2f} mm, "
            f"max {fam['heldout_rmse_m']['max'] * 1e3:.2f} mm)",
            "",
            "| parameter | output error: median / p90 error | coverage of its 95 % interval "
            "| equation error: median / p90 error | coverage |",
            "|---|---|---|---|---|",
        ]
        for name in NAMES:
            cells = [name]
            for method in ("output-error", "equation-error"):
                e = fam[method][name]
                unit = e["error_unit"]
                fmt = (
                    (lambda v: f"{v * 100:.2f} %")
                    if unit == "relative"
                    else ((lambda v: f"{v * 1e3:.1f} ms") if unit == "s" else (lambda v: f"{v:.3f} N"))
                )
                cells.append(f"{fmt(e['median_error'])} / {fmt(e['p90_error'])}")
                cov = e["coverage"]
                if cov != cov:
                    cells.append("-")
                else:
                    from statsmodels.stats.proportion import proportion_confint

                    lo, hi = proportion_confint(e["covered"], e["counted"], method="wilson")
                    cells.append(
                        f"{cov * 100:.0f} % ({e['covered']}/{e['counted']}; Wilson 95 % "
                        f"{lo * 100:.0f}-{hi * 100:.0f} %)"
                    )
            lines.append("| " + " | ".join(cells) + " |")
        for method in ("output-error", "equation-error"):
            m = fam[method]
            lines.append("")
            lines.append(
                f"{method}: {m['identified']} identified, {len(m['refused'])} refused"
                + (f" ({'; '.join(sorted(set(m['refused'])))})" if m["refused"] else "")
                + f"; median {m['seconds_median']:.1f} s per fit"
            )
        lines.append("")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vehicles", type=int, default=30, help="per family (default 30: 60 in all)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--disturbance-n", type=float, default=0.0)
    ap.add_argument(
        "--current-sigma-n",
        type=float,
        default=0.0,
        help="a slow current (Ornstein-Uhlenbeck, 30 s correlation) of this sigma (N)",
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--report", action="store_true", help="print --out's tables as markdown (no flights)")
    ap.add_argument(
        "--reheldout",
        action="store_true",
        help="fly --out's held-out comparisons again from its stored estimates (no fits)",
    )
    args = ap.parse_args()
    if args.reheldout:
        doc = json.loads(args.out.read_text())
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            doc["results"] = pool.map(_reheldout, doc["results"], chunksize=1)
        doc["summary"] = summarize(doc["results"])
        args.out.write_text(json.dumps(doc, indent=1))
    if args.report:
        print(markdown(summarize(json.loads(args.out.read_text())["results"])))
        return 0
    jobs = [
        (f, args.first_seed + i, args.disturbance_n, args.current_sigma_n)
        for i in range(args.vehicles)
        for f in FAMILIES
    ]
    t0 = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        results = pool.map(one, jobs, chunksize=1)
    summary = summarize(results)
    args.out.write_text(
        json.dumps(
            {
                "args": {k: str(v) for k, v in vars(args).items()},
                "seconds": time.perf_counter() - t0,
                "summary": summary,
                "results": results,
            },
            indent=1,
        )
    )
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

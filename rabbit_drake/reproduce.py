"""`rabbit-drake reproduce`: every experiment with and without PI, figures, CSVs and the report.

report.json, schema_version 1 (rates in m/s, torques in N m, times in s; null where there is
no value, never NaN):

- ``schema_version`` (int, 1), ``citation`` (str), ``wall_time_s`` (float),
  ``experiments``: {key ("A", "B", "C"): experiment}, ``provenance``: {``rabbit_drake_version``,
  ``python_version``, ``drake_version``, ``numpy_version``, ``scipy_version``: str, ``seed``: null
  (no run draws random numbers)} (`provenance.provenance`).
- experiment: ``title``, ``setup`` (str); ``paper``, the paper's figures:
  {``steady_rate_with_pi``: float | null (null where the paper gives no single steady rate,
  as in experiment C), ``with_pi``: str, ``steady_rate_without_pi``: float | null,
  ``without_pi``: str, ``peak_torque``: float | null};
  ``gains_check``: {``paper_gains``: {Kp, KI, spectral_radius}, ``recommended_gains``:
  {Kp, KI, spectral_radius}, ``paper_gains_stabilise``: bool, ``paper_gains_too_slow``: bool};
  ``runs``: {label: run}, label one of ``with_pi``, ``with_pi_analysis`` (run only when the
  paper's gains are too slow or do not stabilise), ``without_pi`` and ``realistic`` (the PI run
  of the main gains with a digital controller as on RABBIT: 1 kHz, one sample of delay, the
  150 N m limit, encoder quantisation; absent with ``--ideal-only``);
  ``rate_figure``, ``torque_figure`` (file names in the output directory).
- run: ``label`` (str, as in the figures), ``gains``: {Kp, KI} | null, ``status`` (walking,
  stopped, fell, invalid_impact, timeout), ``reason`` (str), ``steps_walked`` (int),
  ``steady_rate`` (float: mean of the last 5 steps of a run that kept walking, 0 otherwise),
  ``final_rate``, ``peak_torque`` (float | null), ``within_rabbit_torque_limit`` (bool: peak
  torque <= 150 N m), ``saturated_time`` (float, s with a torque at the limit), ``tracking``
  ([segment], empty without PI), ``integration`` ({``integrator``: str, ``accuracy``: float,
  ``derivative_evaluations``, ``steps_taken``: int}: what integrated the run),
  ``csv`` (file name), ``steps`` ([step]: the fields of `closed_loop.StepResult`).
- ``envelopes`` (with ``--beyond`` only): {kind: envelope} for ``speed-range``, ``hip-force``,
  ``mismatch`` and ``push`` of the paper's gait and gains (`rabbit_drake.envelopes`), each with
  its ``figure``, ``wall_time_s`` and ``provenance``.
- segment, one per set-point of the schedule: ``setpoint`` (float), ``from_step`` (int: first
  step the supervisor acts with it), ``to_step`` (int | null: the step before the next
  set-point, null for the last one), ``steps_walked`` (int: steps of the run in the segment),
  ``steps_averaged`` ([first, last] | null: the last up to 5 walked steps of the segment, always
  within the run), ``mean_rate`` (float | null: their mean rate).
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from . import figures
from .closed_loop import StepResult, WalkResult
from .experiments import (
    EXPERIMENTS,
    RABBIT_TORQUE_LIMIT,
    Experiment,
    peak_torque,
    run_experiment,
    steady_rate,
)
from .files import replacing, write_text
from .parallel import Workers, workers_for
from .provenance import provenance
from .step_map import linearise, recommend_gains, spectral_radius
from .supervisor import PiGains

REPORT_SCHEMA_VERSION = 1
CITATION = (
    "Westervelt, Grizzle, Canudas de Wit, Event-based PI control of an underactuated biped walker, CDC 2003"
)
TRACKING_WINDOW = 5  # steps averaged at the end of each set-point segment
# Paper gains whose closed-loop spectral radius on our gait is above this shrink the rate error by
# less than 10 % per step: too slow for the paper's 15-step set-point segments. The analysis'
# gains are then run as well ("show both").
SLOW_RADIUS = 0.9
LABELS = {
    "with_pi": "with PI (paper's gains)",
    "with_pi_analysis": "with PI (analysis' gains)",
    "without_pi": "without PI",
    "realistic": "with PI, digital: 1 kHz, 1 sample delay, 150 N m, encoders",
}


def write_csv(path: Path, result: WalkResult) -> Path:
    names = [f.name for f in fields(StepResult)]
    with replacing(path) as tmp, tmp.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=names)
        writer.writeheader()
        for step in result.steps:
            writer.writerow(step.to_dict())
    return path


def tracking(experiment: Experiment, result: WalkResult, last: int = TRACKING_WINDOW) -> list[dict]:
    """One segment per set-point of the schedule: the mean rate of its last `last` walked steps.

    Only steps the run walked are averaged; a segment the run did not reach has no window.
    """
    rates = {s.step: s.rate for s in result.steps}
    changes = experiment.setpoint.changes
    out = []
    for j, (first, target) in enumerate(changes):
        first = max(first, experiment.pi_from_step)
        to_step = changes[j + 1][0] - 1 if j + 1 < len(changes) else None
        walked = [k for k in sorted(rates) if k >= first and (to_step is None or k <= to_step)]
        window = walked[-last:]
        out.append(
            {
                "setpoint": float(target),
                "from_step": first,
                "to_step": to_step,
                "steps_walked": len(walked),
                "steps_averaged": [window[0], window[-1]] if window else None,
                "mean_rate": float(np.mean([rates[k] for k in window])) if window else None,
            }
        )
    return out


def _finite_or_none(x) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def json_ready(obj):
    """`obj` with every non-finite float replaced by None (JSON has no NaN)."""
    if isinstance(obj, float):
        return _finite_or_none(obj)
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    return obj


def run_entry(
    experiment: Experiment, label: str, result: WalkResult, gains: PiGains | None, csv: str
) -> dict:
    """One run of report.json (see the module docstring)."""
    return {
        "label": LABELS[label],
        "gains": None if gains is None else {"Kp": gains.Kp, "KI": gains.KI},
        "status": result.status,
        "reason": result.reason,
        "steps_walked": len(result.steps),
        "steady_rate": steady_rate(result),
        "final_rate": float(result.steps[-1].rate) if result.steps else None,
        "peak_torque": _finite_or_none(peak_torque(result)),
        # Would RABBIT's actuators (150 N m) have been enough? (Saturated: the limit was applied.)
        "within_rabbit_torque_limit": bool(peak_torque(result) <= RABBIT_TORQUE_LIMIT + 1e-9),
        "saturated_time": float(sum(s.saturated_time for s in result.steps)),
        "tracking": tracking(experiment, result) if gains is not None else [],
        "integration": dict(result.stats),
        "csv": csv,
        "steps": [s.to_dict() for s in result.steps],
    }


def paper_figures(paper: dict) -> dict:
    """An experiment's `paper` figures in the report's schema: numbers or null, and a text for each run.

    A rate given as text (experiment C: "0.40 m/s, then 0.30 m/s, then stops") becomes the text,
    with a null rate.
    """

    def number_and_text(rate, text):
        if isinstance(rate, (int, float)) and not isinstance(rate, bool):
            return float(rate), text if text is not None else f"{rate:.2f} m/s"
        return None, text if text is not None else ("-" if rate is None else str(rate))

    with_rate, with_text = number_and_text(paper.get("steady_rate_with_pi"), paper.get("with_pi"))
    without_rate, without_text = number_and_text(paper.get("steady_rate_without_pi"), paper.get("without_pi"))
    torque = paper.get("peak_torque")
    return {
        "steady_rate_with_pi": with_rate,
        "with_pi": with_text,
        "steady_rate_without_pi": without_rate,
        "without_pi": without_text,
        "peak_torque": float(torque) if isinstance(torque, (int, float)) else None,
    }


def gains_check(experiment: Experiment) -> dict:
    """How the paper's gains do on our gait's linearised step map, and the analysis' choice."""
    lin = linearise(experiment.scenario.load_gait())
    radius = spectral_radius(lin, experiment.gains.Kp, experiment.gains.KI)
    return {
        "paper_gains": {"Kp": experiment.gains.Kp, "KI": experiment.gains.KI, "spectral_radius": radius},
        "recommended_gains": recommend_gains(lin),
        "paper_gains_stabilise": radius < 1,
        "paper_gains_too_slow": SLOW_RADIUS <= radius < 1,
    }


def _verdict(check: dict) -> str:
    r = check["paper_gains"]["spectral_radius"]
    if not check["paper_gains_stabilise"]:
        return f"do NOT stabilise our gait's linearised step map (spectral radius {r:.3f})"
    if check["paper_gains_too_slow"]:
        return (
            f"stabilise our gait's linearised step map, but slowly (spectral radius {r:.3f}: the rate "
            f"error shrinks by {100 * (1 - r):.1f} % per step)"
        )
    return f"stabilise our gait's linearised step map (spectral radius {r:.3f})"


def reason_detail(status: str, reason: str) -> str:
    """The reason without its leading 'status: ' (a walk's reason starts with its status)."""
    return reason.split(": ", 1)[1] if reason.startswith(f"{status}: ") else reason


def outcome(status: str, reason: str, steps_walked: int) -> str:
    """'kept walking for 40 steps' or 'stopped after 5 steps (hip moving backwards: ...)'."""
    if status == "walking":
        return f"kept walking for {steps_walked} steps"
    return f"{status} after {steps_walked} steps ({reason_detail(status, reason)})"


def reproduce(
    out_dir,
    progress=print,
    experiments: dict | None = None,
    realistic: bool = True,
    beyond: bool = False,
    workers: Workers | None = None,
) -> Report:
    """Run the experiments, write every artefact into `out_dir`, return the report (report.json:
    `Report.to_json`).

    `realistic`: also run each experiment's PI run with a digital controller as on RABBIT (run
    ``realistic``: experiments.REALISTIC). `beyond`: add the four robustness envelopes of
    `rabbit_drake.envelopes` for the experiments' gait (key ``envelopes``). `workers`
    (`parallel.Workers`) is where the walks and the envelopes' runs go; None runs them in this
    process (and the envelopes on a process pool of their own). Where they run changes no number.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    experiments = experiments if experiments is not None else EXPERIMENTS
    started = time.perf_counter()
    entries = {}
    plans = {key: _plan(key, exp, realistic, progress) for key, exp in experiments.items()}
    tasks = [(key, label, gains) for key, (_, runs) in plans.items() for label, gains in runs]
    with workers_for(workers) as pool:
        progress(f"running {len(tasks)} walks" + (f" on {pool.describe()}" if workers is not None else ""))
        done = _walk_all(tasks, experiments, pool)
    panels = []
    for key, exp in experiments.items():
        entry, runs = plans[key]
        results = {}
        for label, gains in runs:
            result, seconds = done[key, label]
            results[label] = result
            csv_path = write_csv(out / f"steps-{key}-{label}.csv", result)
            entry["runs"][label] = run_entry(exp, label, result, gains, csv_path.name)
            progress(
                f"[{key}] {label}: {outcome(result.status, result.reason, len(result.steps))}, steady rate "
                f"{steady_rate(result):.4f} m/s, peak torque {peak_torque(result):.1f} N m "
                f"({seconds:.1f} s)"
            )
        title = f"({key.lower()}) {exp.short}"
        shown = [(LABELS[label], result) for label, result in results.items() if label != "realistic"]
        entry["rate_figure"] = figures.rate_figure(out / f"fig2{key.lower()}.png", shown, title).name
        main = "with_pi_analysis" if "with_pi_analysis" in results else "with_pi"
        entry["torque_figure"] = figures.torque_figure(
            out / f"torques-{key}-{main}.png", results[main], f"Experiment {key}, {LABELS[main]}"
        ).name
        panels.append((shown, title))
        entries[key] = entry
    figures.fig2(out / "fig2.png", panels)
    envelopes = beyond_the_paper(out, progress, workers) if beyond else None
    report = Report(
        citation=CITATION,
        experiments=json_ready(entries),
        wall_time_s=round(time.perf_counter() - started, 1),
        envelopes=envelopes,
        provenance=provenance(),
    )
    data = report.to_json()
    write_text(out / "report.json", json.dumps(data, indent=2, allow_nan=False) + "\n")
    write_text(out / "report.md", report_markdown(data))
    progress(f"wrote {out}/report.md, report.json, fig2.png and per-run CSVs in {report.wall_time_s} s")
    return report


@dataclass(frozen=True)
class Report:
    """What `reproduce` found: report.json is `to_json()` (its schema in the module docstring), report.md
    `report_markdown` of it. ``experiments``: key -> the experiment's entry, as report.json has it;
    ``envelopes``: kind -> `envelopes.Envelope` (with ``--beyond``, else None)."""

    citation: str
    experiments: dict
    wall_time_s: float
    envelopes: dict | None = None
    provenance: dict = field(default_factory=dict)
    schema_version: int = REPORT_SCHEMA_VERSION

    def to_json(self) -> dict:
        out = {
            "schema_version": self.schema_version,
            "citation": self.citation,
            "experiments": self.experiments,
        }
        if self.envelopes is not None:
            out["envelopes"] = {kind: e.to_json() for kind, e in self.envelopes.items()}
        out["wall_time_s"] = self.wall_time_s
        out["provenance"] = self.provenance
        return json_ready(out)


def _plan(key: str, exp: Experiment, realistic: bool, progress) -> tuple[dict, list]:
    """The experiment's report entry (without its runs) and its runs: [(label, gains | None)]."""
    progress(f"[{key}] {exp.title}")
    progress(f"[{key}] {exp.describe()}")
    check = gains_check(exp)
    progress(f"[{key}] the paper's gains {_verdict(check)}")
    runs = [("with_pi", exp.gains)]
    if check["paper_gains_too_slow"] or not check["paper_gains_stabilise"]:
        rec = check["recommended_gains"]
        runs.append(("with_pi_analysis", PiGains(rec["Kp"], rec["KI"])))
        progress(f"[{key}] with_pi_analysis: Kp = {rec['Kp']:.4g}, KI = {rec['KI']:.4g}")
    runs.append(("without_pi", None))
    if realistic:
        runs.append(("realistic", runs[1][1] if runs[1][0] == "with_pi_analysis" else exp.gains))
    entry = {
        "title": exp.title,
        "setup": exp.describe(),
        "paper": paper_figures(exp.paper),
        "gains_check": check,
        "runs": {},
    }
    return entry, runs


def _walk(task: tuple) -> tuple[WalkResult, float]:
    """One run of reproduce (picklable, for the worker processes) and its wall time, s."""
    exp, label, gains = task
    t0 = time.perf_counter()
    result = run_experiment(exp, with_pi=gains is not None, gains=gains, realistic=label == "realistic")
    return result, time.perf_counter() - t0


def _walk_all(tasks: list, experiments: dict, pool: Workers) -> dict:
    """{(key, label): (result, seconds)}: every run, on `pool`.

    The runs are independent and deterministic, so where they run changes no number. The
    costliest go first (compliant ground, then the digital controller's 1 kHz updates) so that
    no worker is left with a long run at the end.
    """

    def cost(task):
        key, label, _ = task
        return (experiments[key].scenario.ground == "compliant", label == "realistic")

    ordered = sorted(tasks, key=cost, reverse=True)
    items = [(experiments[key], label, gains) for key, label, gains in ordered]
    results = pool.map(_walk, items)
    return {(key, label): result for (key, label, _), result in zip(ordered, results)}


BEYOND_GAIT = "wgk2003-0.50"


def beyond_the_paper(out: Path, progress, workers: Workers | None = None) -> dict:
    """The four robustness envelopes of the paper's gait and gains, with their figures (their runs on
    `workers`; None: each envelope's own process pool, `envelopes.Runner`)."""
    from .envelopes import KINDS, Runner, envelope

    runner = Runner(pool=workers, progress=False) if workers is not None else None

    entries = {}
    for kind in KINDS:
        t0 = time.perf_counter()
        progress(f"[envelope] {kind} of {BEYOND_GAIT}")
        result = envelope(kind, BEYOND_GAIT, runner=runner)
        name = f"envelope-{kind}.png"
        figures.envelope_figure(out / name, result)
        result = result.with_figure(name, round(time.perf_counter() - t0, 1))
        entries[kind] = result
        progress(f"[envelope] {kind}: {result.line()} ({result.wall_time_s} s)")
    return entries


def _rate(x) -> str:
    return "-" if x is None else f"{x:.4f}"


def _torque(x) -> str:
    return "-" if x is None else f"{x:.1f}"


def _tracking_cell(run: dict) -> str:
    """'0.4: 0.4025; 0: 0.2263 (1 walked)' (set-point: mean of its last walked steps), or '-'."""
    if not run["tracking"]:
        return "-"

    def cell(t):
        few = f" ({t['steps_walked']} walked)" if t["steps_walked"] < TRACKING_WINDOW else ""
        return f"{t['setpoint']:g}: {_rate(t['mean_rate'])}{few}"

    return "; ".join(cell(t) for t in run["tracking"])


def _segment_text(t: dict) -> str:
    span = (
        f"steps {t['from_step']}-{t['to_step']}"
        if t["to_step"] is not None
        else f"from step {t['from_step']}"
    )
    head = f"eta* = {t['setpoint']:g} m/s ({span})"
    if not t["steps_walked"]:
        return f"{head}: not reached"
    first, last = t["steps_averaged"]
    walked = f"{t['steps_walked']} step{'' if t['steps_walked'] == 1 else 's'} walked"
    window = f"step {first}" if first == last else f"mean of steps {first}-{last}"
    return f"{head}: {walked}, {window} = {t['mean_rate']:.4f} m/s"


def report_markdown(report: dict) -> str:
    """report.md from report.json's content."""
    lines = [
        "# Reproduction of the paper's section IV",
        "",
        report["citation"],
        "",
        f"Steady rate: mean of the last {TRACKING_WINDOW} steps of a run that kept walking (0 for a robot "
        f"that stopped). Tracking: for each set-point, the mean rate of the last {TRACKING_WINDOW} steps "
        "walked with it.",
        "",
        "| experiment | run | outcome | tracking (set-point: m/s) | steady rate (m/s) | peak torque (N m) "
        "| within RABBIT's 150 N m | paper |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, e in report["experiments"].items():
        paper = e["paper"]
        for r in e["runs"].values():
            if r["gains"] is not None:  # the PI runs, the digital one included
                ref = f"{paper['with_pi']}, peak {_torque(paper['peak_torque'])} N m"
            else:
                ref = paper["without_pi"]
            status = (
                f"walking ({r['steps_walked']} steps)"
                if r["status"] == "walking"
                else f"{r['status']} after {r['steps_walked']} steps"
            )
            within = "yes" if r["within_rabbit_torque_limit"] else "no"
            if r["saturated_time"] > 0:
                within += f" (limited, {r['saturated_time']:.3f} s at the limit)"
            lines.append(
                f"| {key} | {r['label']} | {status} | {_tracking_cell(r)} | {r['steady_rate']:.4f} | "
                f"{_torque(r['peak_torque'])} | {within} | {ref} |"
            )
    lines.append("")
    for key, e in report["experiments"].items():
        lines += [f"## Experiment {key}: {e['title']}", "", f"Set-up: {e['setup']}.", ""]
        check = e["gains_check"]
        pg, rec = check["paper_gains"], check["recommended_gains"]
        lines.append(
            f"The paper's gains Kp = {pg['Kp']:g}, KI = {pg['KI']:g} {_verdict(check)}; the analysis "
            f"recommends Kp = {rec['Kp']:.3g}, KI = {rec['KI']:.3g} "
            f"(spectral radius {rec['spectral_radius']:.3f})."
        )
        lines.append("")
        for r in e["runs"].values():
            text = (
                f"- {r['label']}: {outcome(r['status'], r['reason'], r['steps_walked'])}; "
                f"steady rate {r['steady_rate']:.4f} m/s, last step {_rate(r['final_rate'])} m/s, "
                f"peak torque {_torque(r['peak_torque'])} N m"
            )
            if r["tracking"]:
                text += ". Tracking: " + "; ".join(_segment_text(t) for t in r["tracking"])
            lines.append(text + ".")
        paper = e["paper"]
        lines += [
            "",
            f"Paper: with PI {paper['with_pi']}, peak torque {_torque(paper['peak_torque'])} N m; "
            f"without PI {paper['without_pi']}.",
            "",
            f"![Fig. 2({key.lower()})]({e['rate_figure']})",
            "",
            f"![torques {key}]({e['torque_figure']})",
            "",
        ]
    if "envelopes" in report:
        from .envelopes import envelope_line

        lines += ["## Beyond the paper: robustness envelopes", ""]
        for kind, e in report["envelopes"].items():
            kp, ki = e["gains"]
            lines.append(f"- **{kind}** ({e['gait']}, Kp = {kp:g}, KI = {ki:g}): {envelope_line(e)}.")
        lines.append("")
        for kind, e in report["envelopes"].items():
            lines += [f"![{kind}]({e['figure']})", ""]
    lines.append(f"Wall time: {report['wall_time_s']} s.")
    return "\n".join(lines) + "\n"

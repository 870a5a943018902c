"""Sweeps and Monte-Carlo studies: variants of one scenario run on the engine, as tables and plots.

A study is a grid (``--grid KEY=V1,V2,...``, every combination) and/or samples (``--sample
KEY=DIST``, ``--samples N`` draws from ``--seed S``); with both, every grid point gets the same N
samples (common random numbers). Point ``i`` is grid point ``i // N``, sample ``i % N``.

Each point runs in the in-process stepper, the same run as ``drive-ros run --in-process`` with its
overrides and seed (the graph gives the same numbers bit for bit, see the README), as one task of
:class:`drive_ros.engine.Engine` (an embedded LocalCluster, which accepts only its own client,
or an existing dask cluster). A point that cannot run is a row with its ``status`` and
``reason``, and the others go on:

- ``ok``: the run ended at its duration;
- ``fault``: a protection trip, a failed controller or a plant that could not be integrated
  (the run ended early; the metrics are those of what was run);
- ``invalid``: its overrides do not validate (a drawn value out of range, say);
- ``error``: any other exception (the reason names it and where it was raised);
- ``lost``: its worker died each time it ran it (killed, out of memory).

Rows stream into ``points.parquet/`` (one Parquet part per batch) or ``points.csv`` as they
arrive, so an interrupted study resumes without running its finished points again (a ``lost``
point is run again). At the end: ``sweep.csv`` (every point in point order), ``sweep.md`` and
``sweep.png`` (a grid: the metrics over the first axis; samples: the outcome distribution and the
sensitivity to each sampled key), ``study.json`` (the definition, counts, timing). Bags
(``--bags failed|all``) are written by the client into ``runs/p<point>/`` as ``drive-ros run``
writes a run directory; the workers send them, so no shared file system is needed.
"""
from __future__ import annotations

import csv
import hashlib
import json
import math
import os
import re
import statistics
import tempfile
import time
import traceback
from contextlib import nullcontext
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drive_ros import api, plot, service
from drive_ros.core.model import Scenario
from drive_ros.core import scenario as scenario_mod
from drive_ros.core.metrics import error_growth
from drive_ros.core.summary import SIGNALS, step_summary, voltage_summary
from drive_ros.plot import axis_label, describe, label, save
from drive_ros.report import fmt

METRICS = ("overshoot", "rise_time", "settling_time", "steady_state_error", "ripple_rms",
           "growth", "stable", "u_applied_max_V")
STATUSES = ("ok", "fault", "invalid", "error", "lost")
COMPLETE = ("ok", "fault")  # a point with an outcome; the others make the study incomplete
BAGS = ("none", "failed", "all")
FORMATS = ("parquet", "csv")
MAX_CHOICES = 1000
FLUSH_ROWS, FLUSH_S = 200, 10.0  # a Parquet part at most this many rows or seconds apart


# -- the study: grid, samples, points -------------------------------------------------------------

def parse_grid(items: list[str]) -> list[tuple[str, list]]:
    """``["a.b=1,2,3", ...]`` -> ``[("a.b", [1, 2, 3]), ...]`` (values parsed as YAML)."""
    grid = []
    for item in items:
        if "=" not in item:
            raise scenario_mod.ScenarioError(item, "a grid axis must look like key.path=v1,v2,...")
        key, text = item.split("=", 1)
        values = [scenario_mod.parse_yaml(v, where=key.strip()) for v in text.split(",")
                  if v.strip()]
        if not values:
            raise scenario_mod.ScenarioError(key, "a grid axis needs at least one value")
        grid.append((key.strip(), values))
    return grid


@dataclass(frozen=True)
class Dist:
    """A sampling distribution: ``uniform(a, b)``, ``normal(mu, sigma)`` or ``choice(v1, ...)``.

    :meth:`draw` maps one uniform number ``u`` in (0, 1) to a value: ``a + (b − a)·u``, the
    inverse normal CDF at ``u``, or the ``⌊n·u⌋``-th of the ``n`` values."""

    kind: str
    args: tuple

    def draw(self, u: float):
        if self.kind == "uniform":
            a, b = self.args
            return a + (b - a) * u
        if self.kind == "normal":
            mu, sigma = self.args
            return statistics.NormalDist(mu, sigma).inv_cdf(u) if sigma > 0 else mu
        return self.args[min(int(u * len(self.args)), len(self.args) - 1)]

    def candidates(self) -> list:
        """Values checked against the scenario before the study starts."""
        if self.kind == "uniform":
            return [*self.args, (self.args[0] + self.args[1]) / 2.0]
        if self.kind == "normal":
            return [self.args[0], self.args[0] + self.args[1]]
        return list(self.args)

    def text(self) -> str:
        return f"{self.kind}({', '.join(json.dumps(a) for a in self.args)})"


_SAMPLE = re.compile(r"\s*([^=]+?)\s*=\s*(uniform|normal|choice)\s*\((.*)\)\s*", re.S)


def parse_sample(item: str) -> tuple[str, Dist]:
    """``"a.b=uniform(0.8, 1.2)"`` -> ``("a.b", Dist("uniform", (0.8, 1.2)))``; the arguments
    are YAML (``choice(null, 0.002)``). ScenarioError naming the key otherwise."""
    m = _SAMPLE.fullmatch(item)
    if not m:
        key = item.split("=", 1)[0].strip() or item
        raise scenario_mod.ScenarioError(key, "a sampled key must look like key.path="
                                              "uniform(a,b), normal(mu,sigma) or choice(v1,...)")
    key, kind, inner = m.groups()
    args = scenario_mod.parse_yaml(f"[{inner}]", where=key)
    if kind == "choice":
        if not 1 <= len(args) <= MAX_CHOICES:
            raise scenario_mod.ScenarioError(key, f"choice needs 1 to {MAX_CHOICES} values")
        return key, Dist(kind, tuple(args))
    if len(args) != 2 or not all(isinstance(a, (int, float)) and not isinstance(a, bool)
                                 and math.isfinite(a) for a in args):
        raise scenario_mod.ScenarioError(key, f"{kind} needs two finite numbers, got {args!r}")
    a, b = map(float, args)
    if kind == "uniform" and not a < b:
        raise scenario_mod.ScenarioError(key, f"uniform(a, b) needs a < b, got {a:g}, {b:g}")
    if kind == "normal" and not b >= 0.0:
        raise scenario_mod.ScenarioError(key, f"normal(mu, sigma) needs sigma >= 0, got {b:g}")
    return key, Dist(kind, (a, b))


@dataclass
class Study:
    """What a sweep runs: the scenario and ``--set``, the grid, the samples and the seed.

    ``seed``: with samples, the study seed (default 0) from which every sample's values and run
    seed come; without, the run seed of every point (default: the scenario's)."""

    path: Path
    overrides: list[str] = field(default_factory=list)
    grid: list[tuple[str, list]] = field(default_factory=list)
    samples: list[tuple[str, Dist]] = field(default_factory=list)
    n_samples: int = 0
    seed: int | None = None

    def __post_init__(self):
        self.path = Path(self.path)
        self.overrides = list(self.overrides)
        self.n_samples = self.n_samples if self.samples else 0

    @property
    def keys(self) -> list[str]:
        return [k for k, _ in self.grid] + [k for k, _ in self.samples]

    @property
    def grid_points(self) -> int:
        return math.prod(len(v) for _, v in self.grid)

    @property
    def n_points(self) -> int:
        return self.grid_points * (self.n_samples if self.samples else 1)

    @property
    def columns(self) -> list[str]:
        """The table's columns (sweep.csv); ``points.*`` has ``point`` first and
        ``seconds, bag`` last."""
        extra = (["sample"] + ([] if "seed" in self.keys else ["seed"])) if self.samples else []
        return [*self.keys, *extra, *METRICS, "status", "reason"]

    def sample(self, s: int) -> tuple[list, int]:
        """Sample ``s``: the values of the sampled keys and its run seed, drawn from the raw
        PCG64 stream of ``SeedSequence(seed, spawn_key=(s,))`` (53-bit uniforms), so a sample
        depends only on the seed and its index."""
        bits = np.random.PCG64(np.random.SeedSequence(self.seed or 0, spawn_key=(s,)))
        raw = bits.random_raw(len(self.samples) + 1)
        u = ((raw[:-1] >> np.uint64(11)).astype(float) + 0.5) * 2.0 ** -53
        return [d.draw(float(x)) for (_, d), x in zip(self.samples, u)], int(raw[-1] >> 1)

    def point(self, i: int) -> tuple[dict, list[str], int | None]:
        """Point ``i``: its table entries (keys, sample, seed), its overrides and run seed."""
        n = self.n_samples if self.samples else 1
        g, s = divmod(i, n)
        values = []
        for _, axis in reversed(self.grid):  # itertools.product order: the last axis fastest
            g, j = divmod(g, len(axis))
            values.append(axis[j])
        values.reverse()
        row, seed = {"point": i}, self.seed
        if self.samples:
            drawn, seed = self.sample(s)
            values += drawn
            row["sample"] = s
        row.update(zip(self.keys, values))
        if self.samples:
            if "seed" in self.keys:
                seed = None  # the key is the run seed
            else:
                row["seed"] = seed
        extra = [f"{k}={json.dumps(v)}" for k, v in zip(self.keys, values)]
        return row, [*self.overrides, *extra], seed

    def check(self) -> None:
        """Validate the scenario with ``--set``, and with each grid value and each sampled key's
        :meth:`Dist.candidates` alone (ScenarioError: a key or value no point could take). A
        point that fails in its combination is an ``invalid`` row, not an error here."""
        scenario_mod.load(self.path, self.overrides, self.seed if not self.samples else None)
        for key, values in [*self.grid, *((k, d.candidates()) for k, d in self.samples)]:
            for v in values:
                scenario_mod.load(self.path, [*self.overrides, f"{key}={json.dumps(v)}"])

    def definition(self) -> dict:
        """What identifies the study (study.json; ``--resume`` needs the same)."""
        text = scenario_mod.read_text(self.path)
        return {"scenario": str(self.path.resolve()),
                "scenario_sha256": hashlib.sha256(text.encode()).hexdigest(),
                "set": self.overrides, "grid": [[k, v] for k, v in self.grid],
                "samples": [[k, d.text()] for k, d in self.samples],
                "n_samples": self.n_samples, "seed": self.seed, "points": self.n_points}


# -- one point, on a worker -----------------------------------------------------------------------

def evaluate(sc: Scenario) -> dict:
    """Run one variant in the stepper; its step metrics, error growth and peak voltage."""
    return metrics(sc, service.run(sc).signals)


def metrics(sc: Scenario, sig: dict) -> dict:
    """The table's metrics of a run's signals (``read_signals`` layout)."""
    step = step_summary(sc, sig)
    row = {k: step.get(k) for k in METRICS[:5]}
    topic, fld, ref_topic, ref_field, _ = SIGNALS[sc.metrics.signal]
    growth = float("nan")
    if "t_step" in step and topic in sig and ref_topic in sig:
        growth = error_growth(sig[topic]["t"] / 1e9, sig[topic][fld], sig[ref_topic][ref_field],
                              step["t_step"])
    row["growth"] = growth
    # decaying: the error envelope at least halves from the second to the last quarter (a limit
    # cycle at the voltage limit has growth ≈ 1; grow the window to judge slow decays)
    row["stable"] = bool(growth < 0.5) if math.isfinite(growth) else None
    row["u_applied_max_V"] = voltage_summary(sig).get("u_applied_max_V")
    return row


def _trip(kind: str, t_s: float, value, threshold, unit) -> str:
    what = f"{kind} at t = {t_s:.6g} s"
    return what + (f": {value:.6g} {unit} > {threshold:.6g} {unit}" if unit else "")


def _where(exc: BaseException) -> str:
    """``Type: message (file:line)`` of an exception, on one line."""
    frames = traceback.extract_tb(exc.__traceback__)
    at = f" ({Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}{at}"


def _run(sc: Scenario, sets: list[str], out: Path | None) -> tuple[dict, str, str]:
    """Run in the stepper, into the run directory ``out`` if given (as ``drive-ros run
    --in-process`` writes it): ``(metrics, status, reason)``."""
    try:
        res = service.run(sc, out=out, overrides=sets, collect=True)
    except ArithmeticError as exc:  # the plant cannot integrate: the bag up to that period
        return {}, "fault", f"plant: {exc}"
    if res.controller_error is not None:
        return {}, "fault", f"controller: {res.controller_error}"
    f = res.summary.get("fault")
    if f:
        return (metrics(sc, res.signals), "fault",
                _trip(f["kind"], f["t_s"], f["value"], f["threshold"], f["unit"]))
    return metrics(sc, res.signals), "ok", ""


def run_point(task: dict) -> dict:
    """One point (a task): validate, run, measure. Returns the row's ``METRICS``, ``status``,
    ``reason`` and ``seconds``, and with ``bags`` all (or failed, for a failed point) the files of
    its run directory (``files``: relative path -> bytes; a failed point is run again with its
    bag, the same run)."""
    t0 = time.monotonic()
    raw, sets, seed, bags = task["raw"], task["overrides"], task["seed"], task["bags"]
    row: dict = {}
    try:
        sc = api._scenario(raw, sets, seed)
    except scenario_mod.ScenarioError as exc:
        return {"status": "invalid", "reason": str(exc), "seconds": time.monotonic() - t0}
    files = None
    try:
        if bags != "all":
            row, status, reason = _run(sc, sets, None)
        if bags == "all" or (bags == "failed" and status != "ok"):
            with tempfile.TemporaryDirectory(prefix="drive-ros-point-") as tmp:
                bag_row = _run(sc, sets, Path(tmp))
                files = _files(Path(tmp))
            if bags == "all":
                row, status, reason = bag_row
    except Exception as exc:  # reported in the table; the other points go on
        status, reason = "error", _where(exc)
    return {**row, "status": status, "reason": reason, "seconds": time.monotonic() - t0,
            **({"files": files} if files else {})}


def _files(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


# -- the stream of rows: points.parquet/ or points.csv --------------------------------------------

def _kind(values) -> str:
    """The column type of a key's values: int, float, bool, str, or json (anything else)."""
    vs = [v for v in values if v is not None]
    if vs and all(isinstance(v, bool) for v in vs):
        return "bool"
    if vs and all(isinstance(v, int) and not isinstance(v, bool) for v in vs):
        return "int" if len(vs) == len(values) else "float"
    if vs and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vs):
        return "float"
    if vs and len(vs) == len(values) and all(isinstance(v, str) for v in vs):
        return "str"
    return "json"


OUTCOME = (*METRICS, "status", "reason", "seconds", "bag")  # what a run gives a point


class Store:
    """The rows of a study as they arrive: ``points.parquet/part-*.parquet`` (a Parquet data
    set, one part per :data:`FLUSH_ROWS` rows or :data:`FLUSH_S` seconds, each written whole
    and then renamed) or ``points.csv`` (a line per row, written at once). :meth:`read` gives
    the outcomes stored so far (a part or line cut short by a kill is dropped)."""

    def __init__(self, out: Path, study: Study, fmt: str = "parquet"):
        self.fmt, self.columns = fmt, ["point", *study.columns, "seconds", "bag"]
        kinds = {k: _kind(v) for k, v in study.grid}
        kinds.update((k, "float" if d.kind != "choice" else _kind(d.args))
                     for k, d in study.samples)
        kinds.update({"point": "int", "sample": "int", "stable": "bool", "status": "str",
                      "reason": "str", "bag": "str"})
        kinds.setdefault("seed", "int")
        self.kinds = {c: kinds.get(c, "float") for c in self.columns}
        self.path = out / ("points.parquet" if fmt == "parquet" else "points.csv")
        self.buffer: list[dict] = []
        self.flushed = time.monotonic()

    def read(self) -> dict[int, dict]:
        """``{point: outcome}`` of the rows stored so far (the table's other columns follow
        from the study)."""
        if self.fmt == "parquet":
            import pyarrow.parquet as pq  # optional (--format csv works without it)

            for p in self.path.glob(".part-*"):  # a part cut short while it was written
                p.unlink()
            rows = [r for part in sorted(self.path.glob("part-*.parquet"))
                    for r in pq.read_table(part, columns=["point", *OUTCOME]).to_pylist()]
            return {r["point"]: {c: r[c] for c in OUTCOME} for r in rows}
        if not self.path.exists():
            return {}
        text = self.path.read_text()
        text = text[:text.rfind("\n") + 1]  # a line cut short by a kill has no end yet
        self.path.write_text(text)
        rows = [dict(zip(self.columns, r)) for r in csv.reader(text.splitlines()[1:])]
        return {int(r["point"]): {c: self._parse(c, r[c]) for c in OUTCOME} for r in rows}

    def add(self, row: dict) -> None:
        if self.fmt == "parquet":
            self.buffer.append(row)
            if len(self.buffer) >= FLUSH_ROWS or time.monotonic() - self.flushed >= FLUSH_S:
                self.flush()
            return
        new = not self.path.exists()
        with open(self.path, "a", newline="") as f:
            w = csv.writer(f)
            if new:
                w.writerow(self.columns)
            w.writerow(["" if row.get(c) is None else row[c] for c in self.columns])

    def flush(self) -> None:
        """Write the buffered rows as one Parquet part (CSV rows are written at once)."""
        self.flushed = time.monotonic()
        if self.fmt != "parquet" or not self.buffer:
            return
        import pyarrow as pa  # optional (--format csv works without it)
        import pyarrow.parquet as pq

        types = {"int": pa.int64(), "float": pa.float64(), "bool": pa.bool_(),
                 "str": pa.string(), "json": pa.string()}
        table = pa.Table.from_pylist(
            [{c: json.dumps(r.get(c)) if self.kinds[c] == "json" else r.get(c)
              for c in self.columns} for r in self.buffer],
            schema=pa.schema([(c, types[self.kinds[c]]) for c in self.columns]))
        self.path.mkdir(exist_ok=True)
        n = len(list(self.path.glob("part-*.parquet")))
        tmp = self.path / f".part-{n:06d}.parquet"
        pq.write_table(table, tmp)
        os.replace(tmp, self.path / f"part-{n:06d}.parquet")
        self.buffer = []

    def _parse(self, c: str, text: str):
        if text == "":
            return "" if self.kinds[c] == "str" else None
        return {"float": float, "bool": lambda t: t == "True", "str": str}[self.kinds[c]](text)


# -- running a study ------------------------------------------------------------------------------

class ResumeError(scenario_mod.ScenarioError):
    """``--resume`` on an output directory of another study."""


def run_sweep(path, grid, out: Path, overrides=(), seed=None, jobs: int = 2,
              progress=None, **kw) -> list[dict]:
    """Evaluate every grid point; write sweep.csv, sweep.md and sweep.png into ``out``
    (:func:`run_study`, whose keywords it takes, e.g. ``samples`` and ``n_samples``)."""
    samples, n = kw.pop("samples", ()), kw.pop("n_samples", 0)
    study = Study(path, list(overrides), list(grid), list(samples), n, seed)
    return run_study(study, Path(out), jobs=jobs, progress=progress, **kw)["rows"]


def _definition(study: Study, fmt: str) -> dict:
    return {**study.definition(), "format": fmt}


def resume_state(study: Study, out: Path, fmt: str) -> dict[int, dict]:
    """The outcomes of the points of ``study`` already done in ``out`` (not those ``lost``,
    which run again); ResumeError if ``out`` holds another study, or none."""
    record_file = out / "study.json"
    if not record_file.exists():
        raise ResumeError("--resume", f"{out} holds no study (no study.json)")
    before = json.loads(record_file.read_text()).get("definition") or {}
    now = _definition(study, fmt)
    if before != now:
        diff = [k for k in now if before.get(k) != now[k]]
        raise ResumeError("--resume", f"{out} holds another study ({', '.join(diff)} differ"
                                      f"{'s' if len(diff) == 1 else ''}); give the same "
                                      f"arguments, or another directory")
    return {i: o for i, o in Store(out, study, fmt).read().items()
            if o["status"] != "lost" and i < study.n_points}


def run_study(study: Study, out: Path, jobs: int = 2, scheduler: str | None = None,
              engine=None, bags: str = "none", fmt: str = "parquet", resume: bool = False,
              progress=None) -> dict:
    """Run every point of ``study`` not yet in ``out`` (all of them unless ``resume``) on
    ``engine`` (default: an :class:`~drive_ros.engine.Engine` of ``jobs`` processes, or on
    ``scheduler``); stream the rows into ``points.*``, then write the tables, the plot and
    ``study.json``. ``progress(done, total, failed, eta_s)`` after every point. Once the last
    point is in, the engine (the caller's too) closes in the background while the tables are
    written (``Engine.close_in_background``; ``close()`` waits for it).

    Returns study.json's record with ``rows`` (every point, in point order). On Ctrl-C the rows
    so far are stored, study.json says ``interrupted``, and KeyboardInterrupt is raised."""
    from drive_ros.engine import Engine, Lost  # dask: loaded when a study runs

    if bags not in BAGS or fmt not in FORMATS:
        raise ValueError(f"bags must be one of {BAGS} and fmt one of {FORMATS}")
    out.mkdir(parents=True, exist_ok=True)
    store, record_file = Store(out, study, fmt), out / "study.json"
    if resume:
        done = resume_state(study, out, fmt)
    elif store.path.exists() or record_file.exists():
        raise ResumeError("--out", f"{out} holds a study (continue it with --resume, or give "
                                   f"another directory)")
    else:
        done = {}
    resumed = len(done)
    todo = [i for i in range(study.n_points) if i not in done]
    record = {"definition": _definition(study, fmt), "state": "running", "bags": bags,
              "resumed_points": resumed, "points_run": 0}
    record_file.write_text(json.dumps(record, indent=2))
    raw = scenario_mod.parse_yaml(scenario_mod.read_text(study.path))
    width = max(5, len(str(study.n_points - 1)))

    def tasks():
        for i in todo:
            _, sets, seed = study.point(i)
            yield {"raw": raw, "overrides": sets, "seed": seed, "bags": bags}

    failed = sum(o["status"] not in COMPLETE for o in done.values())
    t_run = time.monotonic()
    with nullcontext(engine) if engine is not None else \
            Engine(jobs, scheduler, modules=("drive_ros.sweep",)) as eng:
        record["engine"] = {"where": eng.where(), "threads": eng.threads(),
                            "start_s": eng.start_s}
        t_run = time.monotonic()
        try:
            for k, (j, result) in enumerate(eng.map(run_point, tasks(), name="point"), 1):
                i = todo[j]
                outcome = {c: None for c in METRICS}
                outcome.update({"status": "lost", "reason": result.reason, "seconds": None}
                               if isinstance(result, Lost) else result)
                outcome["bag"] = ""
                files = outcome.pop("files", None)
                if files:
                    outcome["bag"] = _write_run(out / "runs" / f"p{i:0{width}d}", files, out)
                store.add({**study.point(i)[0], **outcome})
                done[i] = outcome
                failed += outcome["status"] not in COMPLETE
                if progress is not None:
                    elapsed = time.monotonic() - t_run
                    eta = elapsed / k * (len(todo) - k)
                    progress(len(done), study.n_points, failed, eta)
        except KeyboardInterrupt:
            store.flush()
            record.update(state="interrupted", points_run=len(done) - resumed)
            record_file.write_text(json.dumps(record, indent=2))
            raise
        store.flush()
        eng.close_in_background()  # its teardown overlaps the tables and the figure
        run_s = time.monotonic() - t_run
        rows = [{**study.point(i)[0], **done[i]} for i in range(study.n_points)]
        counts = {s: sum(r["status"] == s for r in rows) for s in STATUSES}
        record.update(state="complete", points_run=len(todo), counts=counts,
                      timing={"run_s": run_s, "points_per_second": len(todo) / run_s
                              if run_s > 0 and todo else None})
        if study.samples:
            record["groups"] = [{"grid": g, **distribution(rs), "sensitivity":
                                 sensitivity(rs, study)} for g, rs in groups(rows, study)]
        write_tables(rows, study, out, record)
        record_file.write_text(json.dumps(record, indent=2, default=str))
        return {**record, "rows": rows}


def _write_run(d: Path, files: dict[str, bytes], out: Path) -> str:
    """A point's run directory as ``drive-ros run`` writes it; its bag's path in ``out``."""
    for rel, data in files.items():
        p = d / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_bytes(data)
    return str((d / "bag").relative_to(out))


def write_tables(rows: list[dict], study: Study, out: Path, record: dict) -> None:
    """sweep.csv (every point, in point order), sweep.md and sweep.png."""
    with open(out / "sweep.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=study.columns, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    title = study.path.stem
    if study.samples:
        (out / "sweep.md").write_text(study_markdown(rows, study, record))
        save(study_figure(rows, study, title), out / "sweep.png")
    else:
        (out / "sweep.md").write_text(markdown_table(rows, study.columns))
        save(sweep_figure(rows, study.keys, title, study.overrides), out / "sweep.png")


# -- outcome distribution and sensitivity (samples) -----------------------------------------------

SUMMARY_METRICS = ("overshoot", "ripple_rms", "settling_time", "rise_time", "growth",
                   "u_applied_max_V")
SENSITIVITY_METRICS = ("stable", "growth", "overshoot", "ripple_rms", "settling_time")


def groups(rows: list[dict], study: Study) -> list[tuple[dict, list[dict]]]:
    """The rows of each grid point (one group without a grid): ``[(grid values, rows)]``."""
    n = study.n_samples
    keys = [k for k, _ in study.grid]
    return [({k: rows[g * n][k] for k in keys}, rows[g * n:(g + 1) * n])
            for g in range(study.grid_points)]


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float] | None:
    """The Wilson score interval (95 %) of a share ``k / n``."""
    if n == 0:
        return None
    p = k / n
    mid, half = p + z * z / (2 * n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (mid - half) / (1 + z * z / n), (mid + half) / (1 + z * z / n)


def distribution(rows: list[dict]) -> dict:
    """Counts by status; over the ``ok`` runs the share judged stable (with its Wilson 95 %
    interval), the share that settled, and p5/p50/p95 of each of :data:`SUMMARY_METRICS`."""
    ok = [r for r in rows if r["status"] == "ok"]
    judged = [r["stable"] for r in ok if r["stable"] is not None]
    out = {"points": len(rows), "counts": {s: sum(r["status"] == s for r in rows)
                                           for s in STATUSES},
           "stable": {"judged": len(judged), "stable": sum(judged),
                      "share": sum(judged) / len(judged) if judged else None,
                      "ci95": wilson(sum(judged), len(judged))},
           "settled_share": (sum(_finite(r["settling_time"]) for r in ok) / len(ok)
                             if ok else None)}
    for m in SUMMARY_METRICS:
        v = np.array([r[m] for r in ok if _finite(r[m])], dtype=float)
        out[m] = {"n": int(v.size), **{f"p{q}": float(np.percentile(v, q)) if v.size else None
                                       for q in (5, 50, 95)}}
    return out


def ranks(x) -> np.ndarray:
    """Ranks 1..n of the finite values ``x``, ties given their mean rank (``method='average'``
    of ``scipy.stats.rankdata``, without its 0.5 s import at the end of every study)."""
    x = np.asarray(x, dtype=float)
    order = np.argsort(x, kind="stable")
    xs = x[order]
    first = np.flatnonzero(np.r_[True, xs[1:] != xs[:-1]])  # where each group of ties starts
    ends = np.r_[first[1:], len(x)]
    out = np.empty(len(x))
    out[order] = np.repeat((first + ends + 1) / 2, ends - first)  # mean of ranks first+1..end
    return out


def spearman(x, y) -> float | None:
    """Spearman's rank correlation (ties get their mean rank); None without variation."""
    if len(x) < 3:
        return None
    rx, ry = ranks(x), ranks(y)
    if np.ptp(rx) == 0 or np.ptp(ry) == 0:
        return None
    return float(np.corrcoef(rx, ry)[0, 1])


def sensitivity(rows: list[dict], study: Study) -> dict:
    """For each sampled key over the ``ok`` runs: a numeric key's Spearman correlation with
    each of :data:`SENSITIVITY_METRICS` (``stable`` as 0/1); a key of other values (``choice``
    of words, say), per value the runs, the share stable and the median overshoot."""
    ok = [r for r in rows if r["status"] == "ok"]
    out = {}
    for key, _ in study.samples:
        if all(_finite(r[key]) for r in ok):
            rho = {}
            for m in SENSITIVITY_METRICS:
                pairs = [(r[key], float(r[m])) for r in ok
                         if r[m] is not None and (m == "stable" or _finite(r[m]))]
                rho[m] = spearman(*zip(*pairs)) if len(pairs) >= 3 else None
            out[key] = {"spearman": rho}
            continue
        by_value = {}
        for r in ok:
            by_value.setdefault(json.dumps(r[key]), []).append(r)
        out[key] = {"by_value": {
            v: {"runs": len(rs), "stable_share": (sum(bool(r["stable"]) for r in rs) / len(rs)),
                "overshoot_p50": (float(np.median([r["overshoot"] for r in rs
                                                   if _finite(r["overshoot"])]))
                                  if any(_finite(r["overshoot"]) for r in rs) else None)}
            for v, rs in by_value.items()}}
    return out


# -- tables and figures ---------------------------------------------------------------------------

def markdown_table(rows: list[dict], cols: list[str]) -> str:
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_md(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def _md(v) -> str:
    return " ".join(fmt(v).split()).replace("|", "\\|") or "–"


def _grid_label(g: dict) -> str:
    return ", ".join(label(k, v) for k, v in g.items()) or "all"


def _pcts(d: dict, scale: float = 1.0) -> str:
    if not d["n"]:
        return "–"
    return " / ".join(fmt(d[f"p{q}"] * scale) for q in (5, 50, 95))


def study_markdown(rows: list[dict], study: Study, record: dict) -> str:
    """sweep.md of a study with samples: what was drawn, the counts, the outcome distribution
    and the sensitivity per grid point, and the points that failed."""
    c = record["counts"]
    lines = [f"# Monte-Carlo study of {study.path.stem}", "",
             f"{study.n_samples} samples per grid point ({study.grid_points} grid points, "
             f"{study.n_points} runs), seed {study.seed or 0}; each sample's values and run seed "
             "are in sweep.csv.", "",
             *[f"- `{k}` ~ {d.text()}" for k, d in study.samples],
             *[f"- grid `{k}` = {', '.join(map(json.dumps, v))}" for k, v in study.grid],
             *[f"- `--set {s}`" for s in study.overrides], "",
             "Runs: " + ", ".join(f"{c[s]} {s}" for s in STATUSES if c[s] or s == "ok") + ".",
             "", "## Outcome distribution (runs ended ok)", "",
             "Stable: the tracking-error envelope at least halves from the second to the last "
             "quarter after the step (95 % Wilson interval). Percentiles p5 / p50 / p95.", "",
             "| grid point | ok runs | stable | settled | overshoot (%) | ripple rms | "
             "settling time (ms) | rise time (ms) | growth |", "|---" * 9 + "|"]
    for g in record["groups"]:
        st = g["stable"]
        share = "–" if st["share"] is None else (
            f"{100 * st['share']:.1f} % ({100 * st['ci95'][0]:.1f}–{100 * st['ci95'][1]:.1f})")
        settled = "–" if g["settled_share"] is None else f"{100 * g['settled_share']:.1f} %"
        lines.append(f"| {_grid_label(g['grid'])} | {g['counts']['ok']} | {share} | {settled} | "
                     f"{_pcts(g['overshoot'])} | {_pcts(g['ripple_rms'])} | "
                     f"{_pcts(g['settling_time'], 1e3)} | {_pcts(g['rise_time'], 1e3)} | "
                     f"{_pcts(g['growth'])} |")
    lines += ["", "## Sensitivity (Spearman rank correlation over the runs ended ok)", "",
              "ρ = +1: the metric grows with the key in every run, 0: no monotonic relation.", "",
              "| grid point | key | " + " | ".join(f"ρ {m}" for m in SENSITIVITY_METRICS) + " |",
              "|---|---|" + "---|" * len(SENSITIVITY_METRICS)]
    for g in record["groups"]:
        for key, s in g["sensitivity"].items():
            if "spearman" in s:
                cells = [_md(None if s["spearman"][m] is None else round(s["spearman"][m], 3))
                         for m in SENSITIVITY_METRICS]
            else:
                cells = ["; ".join(f"{v}: {b['runs']} runs, {100 * b['stable_share']:.0f} % "
                                   f"stable, overshoot p50 {fmt(b['overshoot_p50'])}"
                                   for v, b in s["by_value"].items())] + \
                        [""] * (len(SENSITIVITY_METRICS) - 1)
            lines.append(f"| {_grid_label(g['grid'])} | `{key}` | " + " | ".join(cells) + " |")
    bad = [r for r in rows if r["status"] not in ("ok",)]
    if bad:
        cols = ["point", *study.keys, "status", "reason"]
        lines += ["", f"## Points that did not end ok ({len(bad)}; the first 50)", "",
                  markdown_table(bad[:50], cols).rstrip()]
    return "\n".join(lines) + "\n"


def _value(v) -> float:
    return float(v) if _finite(v) else np.nan


def sweep_figure(rows: list[dict], keys: list[str], title: str, overrides=()):
    """Error growth and overshoot over the first grid axis, one line per other combination.

    Growth is drawn on a symmetric-log axis, so a point with zero growth (no error left) stays
    on the plot; null grid values (a default) are labelled with what they mean."""
    plt = plot.pyplot()

    x_key, rest = keys[0], keys[1:]
    groups_: dict[tuple, list[dict]] = {}
    for r in rows:
        groups_.setdefault(tuple(r[k] for k in rest), []).append(r)
    xs = list(dict.fromkeys(r[x_key] for r in rows))
    numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
    position = (lambda x: x) if numeric else xs.index  # noqa: E731  (categorical: by order)

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 7), sharex=True, layout="constrained")
    for g, rs in groups_.items():
        name = ", ".join(label(k, v) for k, v in zip(rest, g)) or None
        x = [position(r[x_key]) for r in rs]
        ax1.plot(x, [_value(r.get("growth")) for r in rs], "o-", label=name)
        ax2.plot(x, [_value(r.get("overshoot")) for r in rs], "o-", label=name)
    positive = [r["growth"] for r in rows if _finite(r.get("growth")) and r["growth"] > 0]
    floor = 10.0 ** math.floor(math.log10(min(positive))) if positive else 1.0
    ax1.set_yscale("symlog", linthresh=min(floor, 0.1), linscale=0.5)
    ax1.axhline(1.0, color="k", lw=0.8, label="growth 1: undamped")
    ax1.axhline(0.5, color="k", lw=0.8, ls=":", label="growth 0.5: stable below")
    ax1.set_ylabel("error growth (late / early)")
    ax2.set_ylabel("overshoot (%)")
    ax2.set_xlabel(axis_label(x_key))
    if not numeric:
        ax2.set_xticks(range(len(xs)), [label(x_key, x).split(" = ", 1)[1] for x in xs])
    for ax in (ax1, ax2):
        ax.grid(True, lw=0.4, alpha=0.5)
    ax1.legend(fontsize=8)
    changed = describe(overrides)
    fig.suptitle(f"sweep of {title}" + (f" with {', '.join(changed)}" if changed else ""))
    return fig


def study_figure(rows: list[dict], study: Study, title: str):
    """A study with samples: histograms of overshoot, ripple and settling time over the runs
    ended ok (one per grid point, up to 6), and the error growth over each sampled key (up to
    4), stable and unstable runs and faults in their own colours."""
    plt = plot.pyplot()

    keys = [k for k, _ in study.samples][:4]
    ncol = max(3, len(keys))
    fig, axes = plt.subplots(2, ncol, figsize=(3.6 * ncol, 7), layout="constrained",
                             squeeze=False)
    parts = groups(rows, study)
    shown = parts if len(parts) <= 6 else [({}, rows)]
    for ax, (m, unit, scale) in zip(axes[0], (("overshoot", "%", 1.0),
                                              ("ripple_rms", "A or N·m", 1.0),
                                              ("settling_time", "ms", 1e3))):
        for g, rs in shown:
            v = [r[m] * scale for r in rs if r["status"] == "ok" and _finite(r[m])]
            if v:
                ax.hist(v, bins=min(40, max(5, len(v) // 5)), histtype="step", lw=1.2,
                        label=_grid_label(g) if len(shown) > 1 else f"{len(v)} runs")
        ax.set_xlabel(f"{m} ({unit})")
        ax.set_ylabel("runs")
        ax.legend(fontsize=7)
    styles = (("ok", True, "tab:green", "stable"), ("ok", False, "tab:orange", "not stable"),
              ("fault", None, "tab:red", "fault"))
    for ax, key in zip(axes[1], keys):
        xs = list(dict.fromkeys(r[key] for r in rows))
        numeric = all(_finite(x) for x in xs)
        for status, stable, colour, name in styles:
            sel = [r for r in rows if r["status"] == status
                   and (stable is None or bool(r["stable"]) == stable)]
            x = [r[key] if numeric else xs.index(r[key]) for r in sel]
            ax.plot(x, [_value(r["growth"]) for r in sel], ".", color=colour, ms=4,
                    label=f"{name} ({len(sel)})", rasterized=len(sel) > 2000)
        if not numeric:
            ax.set_xticks(range(len(xs)), [json.dumps(x) for x in xs], fontsize=7)
        ax.set_yscale("symlog", linthresh=0.1, linscale=0.5)
        ax.axhline(0.5, color="k", lw=0.8, ls=":")
        ax.set_xlabel(axis_label(key))
        ax.set_ylabel("error growth (late / early)")
        ax.legend(fontsize=7)
    for ax in axes.flat:
        ax.grid(True, lw=0.4, alpha=0.5)
    for ax in axes[1][len(keys):]:
        ax.set_visible(False)
    changed = describe(study.overrides)
    fig.suptitle(f"Monte-Carlo study of {title}: {study.n_points} runs, seed {study.seed or 0}"
                 + (f", with {', '.join(changed)}" if changed else ""))
    return fig

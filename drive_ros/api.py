"""The Python API: run a scenario, read a recorded run, plot it (``import drive_ros``).

    import drive_ros

    res = drive_ros.run("fig2_8a_pi_nominal", overrides={"controller.scale.L_q": 2})
    res.signals["i_s_dq"]["y"]        # numpy arrays per topic and field, as read_signals gives
    res.summary["step"]["overshoot"]  # summary.json
    res.plot("step.png", window=(0.0018, 0.004))

A run writes what ``drive-ros run`` writes (``scenario.yaml``, ``bag/``, ``summary.json``) into
``out``, or into a temporary directory that lives as long as the :class:`Result`.
"""
from __future__ import annotations

import copy
import json
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from drive_ros import launcher, paths, plot, service
from drive_ros.bag.reader import BagReader, read_signals
from drive_ros.core import scenario as scenario_mod
from drive_ros.core.control.contract import plugins_only
from drive_ros.core.model import Scenario, to_dict
from drive_ros.core.pacing import check_real_time_factor

__all__ = ["run", "load_bag", "Result", "MODES"]

MODES = ("in-process", "single-process", "multi-process")  # "graph" is "multi-process"


@dataclass
class Result:
    """A run: its scenario, signals and summary, and where its bag is.

    Attributes
    ----------
    scenario : Scenario or None
        The validated scenario (``drive_ros.core.model``: ``scenario.controller.type``), every
        default filled in (None for a bag without ``scenario.yaml`` beside it).
    signals : dict
        ``{topic: {"t": int64 ns, field: float64 array}}``: the bag's contents
        (``drive_ros.bag.reader.read_signals``); fields ``x, y, z`` (Vector3Stamped) or
        ``position, velocity, effort`` (JointState); units in the README's topic table.
    summary : dict
        ``summary.json``: step metrics, voltage, compute time, faults, ...
    out : Path or None
        The run directory (``scenario.yaml``, ``bag/``, ``summary.json``).
    overrides : tuple of str
        The ``key=value`` overrides of the run, as the plot titles show them.
    exit_code : int
        0, or 1 for a run fault (protection trip, watchdog): then ``summary["fault"]``.
    """

    scenario: Scenario | None
    signals: dict
    summary: dict
    out: Path | None
    overrides: tuple[str, ...] = ()
    exit_code: int = 0
    _tmp: object = field(default=None, repr=False)  # keeps a temporary ``out`` alive

    @property
    def bag(self) -> Path:
        """The rosbag2 directory of the run."""
        return self.out / "bag"

    def plot(self, path=None, window=None, title: str | None = None):
        """The run's figure (``drive_ros.plot.figure``): currents, voltages with the limit,
        torque and speed (IM: rotor flux), the overrides in the title.

        Parameters
        ----------
        path : str or Path, optional
            Write a PNG there and return its path; without it, return the matplotlib Figure.
        window : (t0, t1) or "step", optional
            Zoom to this time window (s), or around the reference step.
        title : str, optional
            Replaces the generated title.
        """
        fig = plot.figure(self.signals, sc=self.scenario, overrides=self.overrides,
                          window=window, title=title)
        return fig if path is None else plot.save(fig, path)


def _overrides(overrides) -> list[str]:
    """``{"a.b": 2}`` or ``["a.b=2"]`` -> ``["a.b=2"]`` (values as YAML)."""
    if overrides is None:
        return []
    if isinstance(overrides, Mapping):
        return [f"{k}={json.dumps(list(v) if isinstance(v, tuple) else v)}"
                for k, v in overrides.items()]
    if isinstance(overrides, str):
        raise TypeError("overrides: give a dict {key: value} or a list of 'key=value' strings")
    return [str(o) for o in overrides]


def _scenario(scenario, overrides: list[str], seed: int | None) -> Scenario:
    if isinstance(scenario, (Mapping, Scenario)):
        raw = to_dict(scenario) if isinstance(scenario, Scenario) else copy.deepcopy(dict(scenario))
        for assignment in overrides:
            scenario_mod.apply_override(raw, assignment)
        if seed is not None:
            raw["seed"] = seed
        return scenario_mod.validate(raw)
    return scenario_mod.load(paths.scenario(str(scenario)), overrides, seed)


def run(scenario, overrides: Mapping | Iterable[str] | None = None, seed: int | None = None,
        mode: str = "in-process", out=None, overwrite: bool = False,
        real_time_factor: float | None = None, references_from=None) -> Result:
    """Run a scenario and return its :class:`Result`.

    Parameters
    ----------
    scenario : str, Path or dict
        A scenario file, the name of one in ``config/scenarios`` (``"demo"``), or a scenario
        mapping (as in a YAML file).
    overrides : dict or list of str, optional
        Changes to the scenario, ``{"controller.scale.L_q": 2}`` or ``["controller.scale.L_q=2"]``
        (the keys of docs/scenario_reference.md, like ``drive-ros run --set``).
    seed : int, optional
        Random seed (replaces the scenario's).
    mode : str
        ``"in-process"`` (default: the core stepper, no ROS graph), ``"single-process"`` or
        ``"multi-process"`` (``"graph"``): the ROS 2 graph over DDS. All give the same bag.
    out : str or Path, optional
        Run directory (must not exist or be empty, unless ``overwrite``; never one a live
        ``drive-ros`` command holds); default a temporary directory, removed with the Result.
    real_time_factor : float, optional
        Simulated time advances at most this many times wall time (1: real time); None or 0
        (default): as fast as possible. summary["pacing"] has the factor reached.
    references_from : str or Path, optional
        A bag whose recorded ``torque_ref`` (speed control: ``speed_ref``) messages become the
        scenario's reference profile, at the periods they were applied (as ``drive-ros run
        --references-from``).

    Raises
    ------
    ScenarioError
        Bad scenario or override (names the field); nothing is written.
    ValueError
        A bad ``mode`` or ``real_time_factor``, a ``references_from`` bag without references
        (or unreadable: ``BagError``); nothing is written.
    ControllerError
        The controller failed (a plug-in: names the class and the period); its ``bag``
        attribute is the closed bag of the run up to then.
    """
    mode = "multi-process" if mode == "graph" else mode
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES} or 'graph', got {mode!r}")
    given = _overrides(overrides)
    sc = _scenario(scenario, given, seed)
    if references_from is not None:
        sc = launcher.references_from(sc, references_from)
    pace = check_real_time_factor(real_time_factor, sc.T_s)
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix=f"drive_ros_{sc.name}_")
        out = Path(tmp.name)
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise FileExistsError(f"{out} exists and is not empty (pass overwrite=True)")
        holder = paths.output_holder(out)
        if holder:
            raise FileExistsError(f"{out} is in use by a live drive-ros process ({holder})")
        shutil.rmtree(out)
    out.mkdir(parents=True, exist_ok=True)
    res = service.run(sc, mode, out, overrides=given, collect=True, real_time_factor=pace)
    if res.controller_error is not None:  # the bag is closed; it lives as long as the exception
        exc = res.controller_error
        exc.bag, exc._tmp = res.bag, tmp
        raise exc
    if res.summary is None:
        raise RuntimeError(f"the {mode} run failed (exit {res.exit_code}), bag not closed: "
                           f"{'; '.join(res.faults) or 'see the node log above'}")
    if res.summary_error is not None:
        raise res.summary_error
    signals = res.signals if res.signals is not None else read_signals(res.bag)
    return Result(sc, signals, res.summary, out, tuple(given), res.exit_code, _tmp=tmp)


def load_bag(path, scenario=None) -> Result:
    """A recorded run: the bag's signals, its scenario, and the ``summary.json`` of its run
    directory if there is one (both read as a scenario is: bounded). A bag is untrusted data:
    a plug-in class its ``scenario.yaml`` names is never imported.

    Parameters
    ----------
    path : str or Path
        The bag directory (``metadata.yaml`` + ``.mcap`` + ``scenario.yaml``; an unfinished
        one is read up to its last complete chunk), the run directory that holds ``bag/``, or
        one ``.mcap`` file (then ``scenario`` is needed).
    scenario : str or Path, optional
        The scenario of the run (a file or a name in config/scenarios); by default the one the
        bag carries: its run directory's ``scenario.yaml``, else the bag directory's.

    Raises
    ------
    drive_ros.bag.BagError
        The bag is missing or damaged.
    drive_ros.core.scenario.ScenarioError
        No scenario (the bag carries none and none is given), or ``scenario.yaml`` or
        ``summary.json`` is invalid (the field names the file).
    """
    path = Path(path)
    bag = path / "bag" if (path / "bag").is_dir() else path
    run_dir = service.run_files(bag)
    file = paths.scenario(str(scenario)) if scenario is not None else \
        service.carried_scenario(bag)
    if file is None:
        raise scenario_mod.ScenarioError("", service.no_scenario(bag, "scenario=NAME|FILE"))
    try:
        with plugins_only():
            sc = scenario_mod.load(file)
    except (scenario_mod.ScenarioError, RecursionError) as exc:
        raise scenario_mod.ScenarioError(str(file), str(exc) or "nested too deeply") from None
    summary = None
    if (run_dir / service.SUMMARY_FILE).exists() or (run_dir / service.SUMMARY_FILE).is_symlink():
        try:
            summary = json.loads(scenario_mod.read_text(run_dir / service.SUMMARY_FILE))
        except (scenario_mod.ScenarioError, ValueError, RecursionError) as exc:
            raise scenario_mod.ScenarioError("summary.json", str(exc) or "nested too deeply") \
                from None
    if summary is not None and not isinstance(summary, dict):
        raise scenario_mod.ScenarioError("summary.json", "expected a JSON object")
    summary = summary or {}
    overrides = summary.get("overrides", [])
    if not (isinstance(overrides, list) and all(isinstance(o, str) for o in overrides)):
        raise scenario_mod.ScenarioError("summary.json", "overrides: expected a list of strings")
    code = summary.get("exit_code", 0)
    with BagReader(bag) as reader:
        signals = reader.signals()
    return Result(sc, signals, summary, run_dir, tuple(overrides),
                  code if isinstance(code, int) else 0)

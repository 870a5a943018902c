"""In-process stepper: runs a whole scenario without ROS, in the lockstep order of the graph.

It calls the same stage methods as the nodes (:mod:`drive_ros.core.bench`) with the same values,
so its records are bit-identical to what a graph run publishes and records.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .model import Scenario
from .bench import (ControllerStage, PlantStage, Record, SensorStage, SpeedStage, n_periods)
from .pacing import Pacer
from .topics import topic_table

# Random stream ids: each stochastic component draws from its own stream of the scenario seed.
SENSOR_STREAM = 1


def sensor_rng(seed: int) -> np.random.Generator:
    """The current sensor's random generator for a scenario seed."""
    return np.random.default_rng([seed, SENSOR_STREAM])


class Bench:
    """All stages of one run, stepped period by period; ``pacer`` holds it to a real-time
    factor (:func:`run`)."""

    def __init__(self, sc: Scenario, real_time_factor: float | None = None):
        self.sc = sc
        self.plant = PlantStage(sc)
        self.sensor = SensorStage(sc, sensor_rng(sc.seed))
        self.controller = ControllerStage(sc)
        self.speed = SpeedStage(sc) if sc.speed_control.enabled else None
        self.pacer = Pacer(real_time_factor)
        self.k = 0

    def step(self) -> list[Record]:
        """One lockstep period k; returns its records."""
        recs = self.plant.outputs()
        t = self.plant.t_ns
        i_abc, rotor = recs[0][2], recs[2][2]  # i_s_abc, rotor_state (PlantStage.outputs)
        meas = self.sensor.measure(t, i_abc, rotor[0], rotor[1])
        recs += meas
        i_meas, rotor_meas = meas[0][2], meas[1][2]
        if self.speed is not None and self.speed.due(self.k):
            ref = self.speed.step(t, rotor_meas[1])
            self.controller.speed_reference(ref[0][2][1], ref[0][2][2])
            recs += ref
        ctrl = self.controller.step(t, i_meas, rotor_meas[0], rotor_meas[1])
        recs += ctrl
        cmd = next(v for topic, _, v in ctrl if topic == self.plant.command_topic)
        self.plant.command(cmd)
        self.k += 1
        return recs


def run(sc: Scenario, sink: Callable[[list[Record]], None] | None = None,
        progress: Callable[[int, int], None] | None = None,
        real_time_factor: float | None = None) -> "Bench":
    """Run a validated scenario; every period's records go to ``sink``. Returns the bench.

    As in the graph, a protection trip (``protection``) ends the run after
    ``PlantStage.post_fault_periods`` more periods in the safe state (``bench.plant.fault``).
    ``real_time_factor``: simulated time advances at most that many times wall time
    (``bench.pacer``, as the plant node paces a graph); None: as fast as possible.
    """
    K = n_periods(sc)
    if K is None:
        raise ValueError("duration: null (until stopped) needs a graph run")
    bench = Bench(sc, real_time_factor)
    step_progress = max(1, K // 10)
    tail = None
    while tail != 0 and (tail is not None or bench.k < K):
        bench.pacer.wait(bench.plant.t_ns)
        recs = bench.step()
        if sink is not None:
            sink(recs)
        if tail is not None:
            tail -= 1
        elif bench.plant.fault is not None:
            tail = bench.plant.post_fault_periods
        elif progress is not None and bench.k % step_progress == 0:
            progress(bench.k, K)
    bench.pacer.wait(bench.plant.t_ns)  # the end of the last period
    return bench


FIELDS = {"vec3": ("x", "y", "z"), "joint": ("position", "velocity", "effort"),
          "scalar": ("data",)}


class SignalCollector:
    """Collects records into ``{topic: {"t": int64 ns, field: float64 array}}``.

    The layout equals ``drive_ros.bag.reader.read_signals`` of a recorded bag.
    """

    def __init__(self, sc: Scenario):
        self.kinds = {t.name: t.kind for t in topic_table(sc)}
        self.rows: dict[str, list] = {}

    def __call__(self, recs: list[Record]) -> None:
        for topic, t, v in recs:
            self.rows.setdefault(topic, []).append((t, *v))

    def signals(self) -> dict[str, dict[str, np.ndarray]]:
        out = {}
        for topic, rows in self.rows.items():
            rows = sorted(rows, key=lambda r: r[0])
            cols = list(zip(*rows))
            d = {"t": np.array(cols[0], dtype=np.int64)}
            for name, col in zip(FIELDS[self.kinds[topic]], cols[1:]):
                d[name] = np.array(col, dtype=float)
            out[topic] = d
        return out

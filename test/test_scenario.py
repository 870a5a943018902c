"""Scenario schema: every bad input is a ScenarioError naming the field, never a traceback."""
from __future__ import annotations

import math

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from drive_ros.core import scenario
from drive_ros.core.scenario import SCHEMA, ScenarioError
from drive_ros.core.stepper import Bench

from conftest import SCENARIOS


def _leaf_paths(schema, prefix=""):
    for key, spec in schema.items():
        path = f"{prefix}.{key}" if prefix else key
        if isinstance(spec, dict):
            yield from _leaf_paths(spec, path)
        else:
            yield path


LEAVES = sorted(_leaf_paths(SCHEMA))
values = st.one_of(
    st.sampled_from([0, 0.0, -1, 1, 2, 1e-300, 1e-7, 1e6, [], [[0, 1e6]]]),
    st.none(), st.booleans(), st.integers(-10**20, 10**20),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
    st.lists(st.lists(st.floats(-1e3, 1e3), max_size=3), max_size=3),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2))


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(LEAVES), values)
def test_any_override_is_valid_or_names_its_field(path, value):
    text = yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
    try:
        sc = scenario.load(SCENARIOS / "demo.yaml", [f"{path}={text}"])
    except ScenarioError as exc:
        assert exc.field.startswith(path.split(".")[0]), (path, value, str(exc))
        return
    # accepted: every number in the result is finite
    def finite(x):
        if isinstance(x, dict):
            return all(finite(v) for v in x.values())
        if isinstance(x, list):
            return all(finite(v) for v in x)
        return not isinstance(x, float) or math.isfinite(x)
    assert finite(sc)
    # and it builds and runs: no exception can surface later inside a node
    bench = Bench(sc)
    for _ in range(3):
        bench.step()


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from(["machine", "controller", "pi", "params", "x", "typo", "L_q"]),
                min_size=1, max_size=4))
def test_unknown_keys_are_rejected_with_their_path(parts):
    path = ".".join(parts)
    if path in LEAVES or any(leaf.startswith(path + ".") for leaf in LEAVES):
        return
    with pytest.raises(ScenarioError) as err:
        scenario.load(SCENARIOS / "demo.yaml", [f"{path}=1"])
    assert err.value.field and path.startswith(err.value.field.split("[")[0].rsplit(".", 1)[0])


def test_messages_name_the_field():
    cases = {"controller.scale.L_q=abc": "controller.scale.L_q: expected a number",
             "duration=-1": "duration: must be > 0.0",
             "T_s=6.25e-5001": "T_s: must be >= 1e-06",
             "inverter.limit=square": "inverter.limit: must be one of",
             "references.torque=[[0.002, 1], [0.001, 2]]": "references.torque[1][0]",
             "nokey=1": "nokey: unknown key"}
    for override, message in cases.items():
        with pytest.raises(ScenarioError, match=message.replace("[", r"\[").replace("]", r"\]")):
            scenario.load(SCENARIOS / "demo.yaml", [override])


def test_consistency_checks():
    with pytest.raises(ScenarioError, match="T_s: must be a whole number of nanoseconds"):
        scenario.load(SCENARIOS / "demo.yaml", ["T_s=3.0769230769e-05"])
    with pytest.raises(ScenarioError, match="inverter.u_dc"):
        scenario.load(SCENARIOS / "demo.yaml", ["inverter.limit=hexagon"])
    with pytest.raises(ScenarioError, match="speed_control.enabled"):
        scenario.load(SCENARIOS / "demo.yaml", ["speed_control.enabled=true"])


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.yaml")), ids=lambda p: p.stem)
def test_dump_reloads_to_the_same_scenario(path, tmp_path):
    sc = scenario.load(path)
    p = tmp_path / "again.yaml"
    p.write_text(scenario.dump(sc))
    assert scenario.load(p) == sc


def test_exponent_without_decimal_point_is_a_number(scenario_file):
    p = scenario_file({"name": "x"})
    p.write_text("name: x\nT_s: 125e-6\nduration: 1e-2\n")
    sc = scenario.load(p)
    assert sc.T_s == 125e-6 and sc.duration == 0.01

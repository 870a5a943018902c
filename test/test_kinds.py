"""The registry of component kinds (drive_ros.core.kinds): one module per machine and current
controller; nothing outside it branches on machine.type / controller.type; the built-in laws, the
induction machine's included, are called through the plug-in contract; validation checks go
through the kinds, not through the bench's builders."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from drive_ros.core import bench, scenario
from drive_ros.core.control.contract import Period
from drive_ros.core.kinds import CONTROLLERS, MACHINES, controller_kind, machine_kind
from drive_ros.core.kinds.im_control import IMLaw
from drive_ros.core.model import Controller, Machine

from conftest import REPO, SCENARIOS

NAMES = "|".join(sorted({*MACHINES, *CONTROLLERS, *(t for m in MACHINES.values()
                                                    for t in m.controllers)}, key=len,
                        reverse=True))
# a comparison with a kind's name, or of machine.type / controller.type with anything
DISPATCH = re.compile(rf'(==|!=)\s*"({NAMES})"|"({NAMES})"\s*(==|!=)'
                      rf'|(machine|controller)\.type\s*(==|!=|in\b|not\s+in\b)')
# comparisons with these names that are no kinds of the scenario: the pole-map cases of the loop
# analysis and the options of `drive-ros analyze` (a PI or deadbeat loop of given R, L, T_s)
NOT_KINDS = {"core/analysis/deadbeat_loop.py": ('kind == "pi"', 'kind != "deadbeat"',
                                                 '"deadbeat") == "pi"'),
             "cli.py": ('a.controller != "pi"', 'a.controller == "pi"')}


def dispatch_sites(package: Path) -> list[str]:
    """``file:line: text`` of every comparison with a kind's name outside ``core/kinds``."""
    out = []
    for path in sorted(package.rglob("*.py")):
        rel = path.relative_to(package).as_posix()
        if rel.startswith("core/kinds/"):
            continue
        for n, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            if DISPATCH.search(code) and not any(ok in code for ok in NOT_KINDS.get(rel, ())):
                out.append(f"{rel}:{n}: {line.strip()}")
    return out


def test_no_dispatch_on_a_kind_name_outside_the_kind_modules():
    assert dispatch_sites(REPO / "drive_ros") == []


def test_the_dispatch_check_finds_a_comparison(tmp_path):
    """The check finds the pre-registry code's kind of branch (bench.py had 19 of them)."""
    (tmp_path / "core").mkdir()
    (tmp_path / "core" / "bench.py").write_text(
        'if self.kind == "im":\n    pass\nif sc.controller.type in ("pi", "deadbeat"):\n'
        '    pass\nif kind != "synrm":  # the SynRM\n    pass\n')
    (tmp_path / "core" / "kinds").mkdir()
    (tmp_path / "core" / "kinds" / "im.py").write_text('if sc.machine.type == "im":\n    pass\n')
    assert [s.split(":")[1] for s in dispatch_sites(tmp_path)] == ["1", "3", "5"]


def test_every_type_of_the_schema_has_its_kind():
    """The schema's machine.type and controller.type choices are exactly what the registry
    serves (the saturated PMSM is machine.type pmsm with machine.saturation_q)."""
    from dataclasses import fields

    def choices(cls, name):
        return set(next(f for f in fields(cls) if f.name == name).metadata["spec"].choices)

    assert choices(Machine, "type") == {m.type for m in MACHINES.values()}
    assert choices(Controller, "type") == {t for m in MACHINES.values() for t in m.controllers}
    served = {k.name for m in MACHINES.values() for k in m.controllers.values()}
    assert served == set(CONTROLLERS)


@pytest.mark.parametrize("name, machine, controller", [
    ("fig2_8a_pi_nominal", "pmsm", "pi"), ("fig5_9d_mpc_daqp_n3", "pmsm", "mpc"),
    ("figE_2_fcs_runup_24A_q1_0", "pmsm_saturated", "fcs"),
    ("fig4_15c_synrm_mtpa_0rpm", "synrm", "deadbeat"),
    ("fig4_16c_im_mixed_torque_step_0rpm", "im", "im_deadbeat"),
    ("fig4_17a_im_pi_1500rpm_harmonics", "im", "im_pi")])
def test_a_scenario_selects_its_kinds(name, machine, controller):
    sc = scenario.load(SCENARIOS / f"{name}.yaml")
    assert machine_kind(sc).name == machine and controller_kind(sc).name == controller


@pytest.mark.parametrize("name", ["fig4_16c_im_mixed_torque_step_0rpm",
                                  "fig6_5a_im_dynamic_torque_step_1_0Nm"])
def test_the_induction_machine_law_is_called_through_the_contract(name):
    """The IM's field-oriented law (deadbeat with the flux loop and the efficiency optimizer
    among them) gets a Period each period, like a plug-in, and no bypass remains."""
    sc = scenario.load(SCENARIOS / f"{name}.yaml", ["duration=0.001"])
    stage = bench.ControllerStage(sc)
    assert isinstance(stage.law, IMLaw) and not hasattr(stage, "_step_im")
    seen, step = [], stage.law.step

    def spy(p):
        seen.append(p)
        return step(p)

    stage.law.step = spy
    plant, sensor = bench.PlantStage(sc), bench.SensorStage(sc, np.random.default_rng(0))
    for _ in range(5):
        a = plant.analog()
        meas = sensor.measure(plant.t_ns, a["i_abc"], float(a["theta_m"]), float(a["omega_m"]))
        (_, _, i), (_, _, (th, w, _z)) = meas
        out = stage.step(plant.t_ns, i, th, w)
        plant.command(next(v for topic, _t, v in out if topic == "u_s_ab_cmd"))
    assert len(seen) == 5 and all(isinstance(p, Period) for p in seen)
    assert [p.k for p in seen] == [0, 1, 2, 3, 4]


@pytest.mark.parametrize("name", ["fig4_16a_im_conv_torque_step_0rpm_iron_loss",
                                  "fig4_15c_synrm_mtpa_0rpm", "figE_2_fcs_runup_24A_q1_0",
                                  "fig5_9d_mpc_daqp_n3"])
def test_validation_does_not_call_the_bench_parameter_builders(name, monkeypatch):
    """The validator's cross-checks call the kinds, not drive_ros.core.bench's builders."""
    def refuse(sc):
        raise AssertionError("the validator called a builder of drive_ros.core.bench")

    monkeypatch.setattr(bench, "machine_params", refuse)
    monkeypatch.setattr(bench, "controller_params", refuse)
    sc = scenario.load(SCENARIOS / f"{name}.yaml")
    assert sc.name == name


def test_a_kind_check_names_its_field():
    """A check of a kind module still reaches the user as a field-named error."""
    base = SCENARIOS / "fig4_16c_im_mixed_torque_step_0rpm.yaml"
    with pytest.raises(scenario.ScenarioError, match="machine.type: im supports controller.type "
                                                     "pi or deadbeat, got 'mpc'"):
        scenario.load(base, ["controller.type=mpc"])
    with pytest.raises(scenario.ScenarioError, match="^inverter.hold: the induction machine"):
        scenario.load(base, ["inverter.hold=dq"])
    with pytest.raises(scenario.ScenarioError, match="^controller.im.optimizer.mode: "):
        scenario.load(SCENARIOS / "fig4_17a_im_pi_1500rpm_harmonics.yaml",
                      ["controller.im.optimizer.mode=static"])


def test_the_open_loop_kind_lives_in_its_module():
    """Adding or moving a kind touches its module: the open-loop source, its law and its
    registration are in core/kinds/openloop.py; elsewhere only the registry's import and the
    machines' lists of what they support name it."""
    package = REPO / "drive_ros"
    uses = sorted(p.relative_to(package).as_posix() for p in package.rglob("*.py")
                  if re.search(r"OpenLoop(Voltage|Law)\b", p.read_text()))
    assert uses == ["core/kinds/openloop.py"]

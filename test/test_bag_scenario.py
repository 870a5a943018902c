"""Every bag carries its validated scenario: ``scenario.yaml`` in the bag directory, the text of
the run directory's, so a bag directory copied out of its run directory is regressed, plotted
and loaded on its own; a ``.mcap`` file alone is not, and says so (README, "Bags and
determinism": "A bag carries its scenario")."""
from __future__ import annotations

import json
import shutil

import pytest

import drive_ros
from drive_ros.core.scenario import ScenarioError

from conftest import run_cli
from test_trust_boundary import _one_line

SHORT = ["--set", "duration=0.004"]


@pytest.fixture(scope="module", params=["in-process", "single-process", "multi-process"])
def moved(request, tmp_path_factory):
    """A run in each mode (the graph modes: the recorder node writes the bag's copy), and its
    bag directory copied out of the run directory: ``(run directory, moved bag)``."""
    root = tmp_path_factory.mktemp(request.param)
    mode = [] if request.param == "multi-process" else [f"--{request.param}"]
    run_cli("run", "fig2_8a_pi_nominal", "--out", root / "run", *mode, *SHORT)
    shutil.copytree(root / "run" / "bag", root / "elsewhere" / "bag")
    return root / "run", root / "elsewhere" / "bag"


def test_the_bag_directory_carries_the_run_directorys_scenario(moved):
    run, bag = moved
    assert (bag / "scenario.yaml").read_bytes() == (run / "scenario.yaml").read_bytes()
    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap", "metadata.yaml",
                                                     "scenario.yaml"]


def test_a_moved_bag_directory_is_regressed_plotted_and_loaded_on_its_own(moved, tmp_path):
    run, bag = moved
    report = json.loads(run_cli("regress", bag).stdout)
    assert report["identical"] and report["topics"]["u_s_dq_cmd"]["samples"] == 64
    # it is the carried scenario that is used: a changed one diverges
    proc = run_cli("regress", bag, "--set", "controller.scale.L_q=1.1", check=False)
    assert proc.returncode == 1 and not json.loads(proc.stdout)["identical"]
    run_cli("plot", bag, "--out", tmp_path / "p.png")
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    back = drive_ros.load_bag(bag)
    assert back.scenario == drive_ros.load_bag(run).scenario
    assert back.scenario.name == "fig2_8a_pi_nominal" and back.summary == {}
    info = json.loads(run_cli("info", bag, "--json").stdout)
    assert info["scenario"] == {"file": str(bag / "scenario.yaml"),
                                "name": "fig2_8a_pi_nominal", "seed": back.scenario.seed}


def test_the_run_directorys_scenario_comes_before_the_bag_directorys(moved, tmp_path):
    """Inside its run directory the run's scenario.yaml is used; the bag's only outside."""
    run, _ = moved
    work = tmp_path / "run"
    shutil.copytree(run, work)
    run_cli("run", "fig4_3a_conv_L_nominal", "--in-process", "--out", tmp_path / "o", *SHORT)
    shutil.copy(tmp_path / "o" / "scenario.yaml", work / "bag" / "scenario.yaml")
    assert json.loads(run_cli("regress", work / "bag").stdout)["identical"]
    assert drive_ros.load_bag(work).scenario.controller.type == "pi"
    shutil.move(work / "scenario.yaml", tmp_path / "aside.yaml")
    assert drive_ros.load_bag(work).scenario.controller.type == "deadbeat"


def test_a_mcap_file_alone_or_a_bag_without_scenario_is_refused_with_one_line(moved, tmp_path):
    """regress and plot: exit 2, one line that says what is missing and offers --scenario;
    with --scenario they work; load_bag raises ScenarioError, nothing is written."""
    run, _ = moved
    lone = tmp_path / "bag_0.mcap"
    shutil.copy(run / "bag" / "bag_0.mcap", lone)
    bare = tmp_path / "bare"
    shutil.copytree(run / "bag", bare)
    (bare / "scenario.yaml").unlink()  # as a bag recorded before bags carried their scenario
    for path, words in ((lone, "is a .mcap file alone"), (bare, "carries no scenario.yaml")):
        for command in (["regress", path], ["plot", path, "--out", tmp_path / "x.png"]):
            proc = run_cli(*command, check=False)
            assert proc.returncode == 2, proc.stderr
            line = _one_line(proc)
            assert words in line and "--scenario NAME|FILE" in line, line
        assert not (tmp_path / "x.png").exists()
        with pytest.raises(ScenarioError, match="scenario=NAME"):
            drive_ros.load_bag(path)
        report = json.loads(run_cli("regress", path, "--scenario", "fig2_8a_pi_nominal").stdout)
        assert report["identical"]
        run_cli("plot", path, "--scenario", "fig2_8a_pi_nominal", "--out", tmp_path / "y.png")
        assert drive_ros.load_bag(path, "fig2_8a_pi_nominal").scenario.name == \
            "fig2_8a_pi_nominal"
        info = run_cli("info", path)  # info checks any bag, and says it carries none
        assert "scenario   none carried" in info.stdout
    # a given scenario of another run is still refused (the bag's own facts)
    proc = run_cli("regress", lone, "--scenario", "fig4_16a_im_conv_torque_step_0rpm",
                   check=False)
    assert proc.returncode == 2 and "machine.type" in _one_line(proc)


def test_recover_copies_the_scenario_the_bag_carries(moved, tmp_path):
    _, bag = moved
    run_cli("recover", bag, "--out", tmp_path / "copy")
    assert (tmp_path / "copy" / "scenario.yaml").read_bytes() == \
        (bag / "scenario.yaml").read_bytes()
    assert json.loads(run_cli("regress", tmp_path / "copy").stdout)["identical"]

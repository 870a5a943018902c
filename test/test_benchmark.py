"""The benchmark harness (drive_ros.benchmark): one name, and its plant-step timing runs.

Benchmarks, not timed tests: nothing here asserts a speed.
"""
import subprocess
import sys

from drive_ros import benchmark

from conftest import REPO


def test_the_harness_is_drive_ros_benchmark_and_bench_is_the_test_bench_only():
    out = subprocess.run([sys.executable, "-m", "drive_ros.benchmark", "--help"], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and "--plants" in out.stdout
    old = subprocess.run([sys.executable, "-m", "drive_ros.bench", "--help"], cwd=REPO,
                         capture_output=True, text=True, timeout=120)
    assert old.returncode != 0 and "No module named drive_ros.bench" in old.stderr


def test_plant_step_times(tmp_path):
    name, sets = benchmark.PLANT_CASES["saturated pmsm rk4 (fcs)"]
    r = benchmark.step_times(REPO, name, sets, 40, tmp_path, ("plant",))
    assert set(r) == {"plant"}
    s = r["plant"]
    assert 0 < s["p50_us"] <= s["p99_us"] and 0.0 <= s["preempted_fraction"] <= 1.0
    both = benchmark.step_times(REPO, name, sets, 40, tmp_path, ("controller", "plant"))
    assert set(both) == {"controller", "plant"}


def test_profile_times_every_part_and_leaves_the_bag_unchanged(tmp_path):
    from drive_ros import launcher, paths
    from drive_ros.core import scenario

    name = paths.scenario("speed_step_pi")  # speed PI on: every part of PROFILE_PARTS runs
    r = benchmark.profile_breakdown(name, 0.02, tmp_path)
    assert r["periods"] == 320
    untimed = [label for label, _, _ in benchmark.PROFILE_PARTS
               if not r["parts"][label]["us_per_period"] > 0]
    assert untimed == []
    plain = tmp_path / "plain" / "bag"
    launcher.run_in_process(scenario.load(name, ["duration=0.02"]), plain)
    profiled = tmp_path / "profile" / "bag"
    assert (profiled / "bag_0.mcap").read_bytes() == (plain / "bag_0.mcap").read_bytes()

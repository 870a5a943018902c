"""The in-process bag path in a child process (``drive_ros.bag.recording.ChildRecording``): the
same bytes as the inline path, for the demo, the speed PI (periods of two layouts) and the IM; a
run interrupted by Ctrl-C, or whose process was killed, leaves a closed bag of a prefix of the
run; a bad ``DRIVE_ROS_BAG_WRITER`` is refused before anything is written."""
from __future__ import annotations

import errno
import os
import select
import signal
import subprocess
import time
import types

import numpy as np
import pytest

from conftest import CLI, REPO, SCENARIOS, run_cli
from drive_ros.bag import recording
from drive_ros.core import scenario, stepper
from drive_ros.core.topics import topic_table
from drive_ros.bag.reader import read_signals

T = 62_500  # ns, the demo's period
FILES = ("bag/bag_0.mcap", "bag/metadata.yaml", "summary_signals.npz")


@pytest.mark.parametrize("scenario", ["demo", "speed_step_pi",
                                      "fig4_16c_im_mixed_torque_step_0rpm"])
def test_the_child_writes_the_bytes_of_the_inline_path(scenario, tmp_path):
    outs = {}
    for writer in ("inline", "child"):
        outs[writer] = tmp_path / writer
        run_cli("run", scenario, "--in-process", "--set", "duration=0.01", "--out",
                outs[writer], env={**os.environ, "DRIVE_ROS_BAG_WRITER": writer})
    for name in FILES:
        assert (outs["inline"] / name).read_bytes() == (outs["child"] / name).read_bytes(), name


def _wait_for(path, timeout: float = 120.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists():
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("how", ["ctrl-c", "sigkill"])
def test_an_interrupted_or_killed_run_leaves_a_closed_bag_of_a_prefix(how, tmp_path):
    out = tmp_path / "run"
    env = {**os.environ, "DRIVE_ROS_BAG_WRITER": "child"}
    proc = subprocess.Popen([*CLI, "run", "demo", "--in-process", "--set", "duration=60",
                             "--out", str(out)], cwd=REPO, env=env, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        for line in proc.stderr:  # the first progress line: 10 % of the run is done
            if "progress" in line:
                break
        if how == "ctrl-c":  # Ctrl-C reaches the whole process group, the child too
            os.killpg(proc.pid, signal.SIGINT)
            assert proc.wait(timeout=120) == 130
            assert (out / "summary.json").exists()
        else:
            proc.kill()
            proc.wait(timeout=120)
        assert _wait_for(out / "bag" / "metadata.yaml"), "the child did not close the bag"
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    sig = read_signals(out / "bag")
    t = sig["i_s_abc"]["t"]
    assert len(t) >= 96_000  # at least the periods before the progress line
    np.testing.assert_array_equal(t, np.arange(len(t)) * T)


def test_a_bad_writer_variable_is_refused_before_anything_is_written(tmp_path):
    proc = run_cli("run", "demo", "--in-process", "--out", tmp_path / "run", check=False,
                   env={**os.environ, "DRIVE_ROS_BAG_WRITER": "thread"})
    assert proc.returncode == 2
    assert "DRIVE_ROS_BAG_WRITER must be one of auto, child, inline" in proc.stderr
    assert not (tmp_path / "run").exists()


class _FullDisk:
    """A recording whose disk fills at the ``fail_at``-th period (what the child owns)."""

    def __init__(self, fail_at: int):
        self.n, self.fail_at, self.collector = 0, fail_at, None
        self.writer = types.SimpleNamespace(flush=lambda: None)

    def add_records(self, recs) -> None:
        self.n += 1
        if self.n == self.fail_at:
            raise OSError(errno.ENOSPC, "No space left on device")

    def close(self) -> None:
        pass

    def abandon(self) -> None:
        pass


@pytest.mark.parametrize("when", ["during the run", "at close"])
def test_the_childs_error_reaches_the_parent_with_its_errno(when, tmp_path):
    batch = recording.CHILD_BATCH
    rec = recording.ChildRecording(_FullDisk(fail_at=1), tmp_path / "stream.npz")
    with pytest.raises(OSError) as err:
        for k in range(batch):  # the first batch: the child fails on its first period
            rec.add_records([("i_s_abc", k, (0.0, 0.0, 0.0))])
        # the child has ended (its error pipe is readable) before the next batch is sent
        assert select.select([rec._err], [], [], 60)[0]
        if when == "during the run":
            for k in range(batch):
                rec.add_records([("i_s_abc", k, (0.0, 0.0, 0.0))])
        else:
            rec.add_records([("i_s_abc", 0, (0.0, 0.0, 0.0))])
        rec.close()
    assert err.value.errno == errno.ENOSPC and "No space left" in str(err.value)
    rec.close()  # closing again changes nothing



class _Replay:
    """A recording that writes what reached it, each value's type and bits, to ``path``."""

    def __init__(self, path):
        self.path, self.got, self.collector = path, [], None
        self.writer = types.SimpleNamespace(flush=lambda: None)

    def add_records(self, recs) -> None:
        self.got.append([(t, k, [(type(v).__name__, v.hex()) for v in values])
                         for t, k, values in recs])

    def close(self) -> None:
        self.path.write_text(repr(self.got))

    def abandon(self) -> None:
        pass


def test_the_child_gets_every_record_bit_for_bit(tmp_path):
    """Every period, in order, in full batches and the last part batch; NaN, −0, a
    subnormal and the extremes keep their bits; periods of several layouts."""
    rng = np.random.default_rng(7)
    odd = (float("nan"), -0.0, 5e-324, 1.7976931348623157e308)
    periods = [[("i_s_abc", k, tuple(float(x) for x in rng.standard_normal(3)))]
               + ([("sig", k + 62_500, odd[k % 2:k % 2 + 3])] if k % 7 == 3 else [])
               for k in range(3 * recording.CHILD_BATCH + 5)]
    rec = recording.ChildRecording(_Replay(tmp_path / "got.txt"), tmp_path / "stream.npz")
    for recs in periods:
        rec.add_records(recs)
    rec.close()
    want = _Replay(tmp_path / "want.txt")
    for recs in periods:
        want.add_records(recs)
    want.close()
    assert (tmp_path / "got.txt").read_text() == (tmp_path / "want.txt").read_text()


def test_a_record_of_numpy_scalars_fails_the_run_loudly(tmp_path):
    """marshal hands a numpy scalar over as its bytes: the child's writer refuses them, and the
    parent raises, instead of writing a wrong bag (no stage makes one: the test below)."""
    topics = [t for t in topic_table(scenario.load(SCENARIOS / "demo.yaml"))
              if t.name == "i_s_abc"]
    bag = recording.open_recording(tmp_path / "bag", topics, 0, T)
    rec = recording.ChildRecording(bag, tmp_path / "stream.npz")
    with pytest.raises(OSError, match="float"):
        for k in range(2 * recording.CHILD_BATCH):
            rec.add_records([("i_s_abc", k * T, (np.float32(1.0), 0.0, 0.0))])
        rec.close()
    rec.close()


def _exact(periods) -> set:
    """What in ``periods`` is not a list of (str, int, tuple of float) records exactly."""
    odd = set()
    for recs in periods:
        if type(recs) is not list:
            odd.add(("period", type(recs).__name__))
            continue
        for r in recs:
            if type(r) is not tuple or len(r) != 3 or type(r[0]) is not str or \
                    type(r[1]) is not int or type(r[2]) is not tuple:
                odd.add((str(r[0]), "record", repr(r)[:80]))
            else:
                odd |= {(r[0], type(v).__name__) for v in r[2] if type(v) is not float}
    return odd


def test_every_stage_makes_records_of_python_types_exactly():
    """What the child's marshal carries bit for bit, for every shipped scenario (a trip and
    its safe state included) and a plug-in whose values are numpy scalars and arrays."""
    probe = SCENARIOS.parent.parent / "examples" / "pi_backemf.py"
    runs = {f.name: scenario.load(f, ["duration=0.02"])
            for f in sorted(SCENARIOS.glob("*.yaml"))}
    runs["plug-in"] = scenario.load(SCENARIOS / "fig2_8a_pi_nominal.yaml", [
        "duration=0.005", "controller.type=custom", f"controller.custom.class={probe}:PIBackEMF"])
    runs["trip"] = scenario.load(SCENARIOS / "demo.yaml", [
        "duration=0.02", "references.torque=[[0,0],[0.001,5.0]]", "protection.i_trip=3.0"])
    odd = {}
    for name, sc in runs.items():
        periods = []
        bench = stepper.run(sc, sink=periods.append)
        assert (bench.plant.fault is not None) == (name == "trip"), name
        if _exact(periods):
            odd[name] = _exact(periods)
    assert len(runs) > 100 and not odd, odd

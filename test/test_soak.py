"""The soak benchmark's bag check (``drive_ros.soak.missed_periods``) on real bags: a complete run
misses no period of any loop topic, and a copy without one message misses exactly that one. The
bag's topic names are fully qualified (``/i_s_abc``), the topic table's are not (a check that
matched no topic reported 0 periods and 0 missing)."""
from __future__ import annotations

from conftest import run_cli
from drive_ros import paths, soak
from drive_ros.bag.reader import read_raw
from drive_ros.bag.recording import DATA_QOS_YAML
from drive_ros.bag.writer import BagWriter
from drive_ros.core import scenario as scenario_mod

PERIODS = 80  # 5 ms of the demo at 16 kHz


def test_missed_periods_counts_every_loop_topic_of_a_real_bag(tmp_path):
    run_cli("run", "demo", "--in-process", "--set", f"duration={PERIODS * 62.5e-6}",
            "--out", tmp_path / "run")
    bag = tmp_path / "run" / "bag"
    sc = scenario_mod.load(paths.scenario("demo"), [f"duration={PERIODS * 62.5e-6}"])
    full = soak.missed_periods(bag, sc)
    assert len(full["per_topic"]) == 12
    assert full["last_complete_period"] >= PERIODS - 2
    assert full["total_missing"] == 0

    messages = list(read_raw(bag))
    dropped = next(m for m in messages if m.topic == "/i_s_dq" and m.log_ns == 10 * 62_500)
    copy = tmp_path / "copy"
    with BagWriter(copy) as w:
        for name, type_name in dict((m.topic, m.type) for m in messages).items():
            w.add_topic(name, type_name, DATA_QOS_YAML)
        for m in messages:
            if m is not dropped:
                w.write(m.topic, m.data, m.log_ns, m.publish_ns)
    cut = soak.missed_periods(copy, sc)
    assert cut["messages"] == full["messages"] - 1
    assert cut["last_complete_period"] == full["last_complete_period"]
    assert {k: v["missing"] for k, v in cut["per_topic"].items() if v["missing"]} == \
        {"i_s_dq": 1}

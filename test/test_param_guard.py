"""Protection cannot be turned off from outside (README, "Run integrity"): a foreign process
that calls the bench nodes' parameter services. Before the run arms, a protection setting is
accepted within its bounds and logged and recorded with its caller; once the run is armed every
call is refused, and a stalled controller still trips the watchdog."""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time

import yaml

from drive_ros.launcher import DomainLease

from conftest import run_cli
from test_faults import Run, _rosbags_count

# A node that calls the bench nodes' parameter services: set_param(target, name, float value)
# -> {target, name, value, ok, reason}; arm() creates the torque_ref publisher that a run with
# --wait-for-publishers 1 waits for, and returns once the run's first /clock arrives. The script
# then goes on with what the test appends.
PARAM_CLIENT = textwrap.dedent("""
    import json, sys, rclpy
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node("attacker")

    def set_param(target, name, value):
        cli = node.create_client(SetParameters, f"{target}/set_parameters")
        assert cli.wait_for_service(timeout_sec=120), target
        p = Parameter(name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                      double_value=value))
        future = cli.call_async(SetParameters.Request(parameters=[p]))
        rclpy.spin_until_future_complete(node, future, timeout_sec=120)
        result = future.result().results[0]
        return {"target": target, "name": name, "value": value, "ok": result.successful,
                "reason": result.reason}

    def arm():
        ref = node.create_publisher(Float64, "/torque_ref", 10)  # now the run arms and starts
        clock = []
        node.create_subscription(Clock, "/clock", clock.append,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        while not clock:
            rclpy.spin_once(node, timeout_sec=0.1)
        return ref
""")
ATTACKER = PARAM_CLIENT + textwrap.dedent("""
    # the run waits for a torque_ref publisher (--wait-for-publishers 1): not armed yet
    before = [set_param("/plant", "command_timeout", 2.0),     # within bounds: accepted
              set_param("/plant", "command_timeout", 3600.0)]  # beyond them: refused
    ref = arm()
    armed = [set_param(t, "command_timeout", v) for t in
             ("/plant", "/current_sensor", "/controller", "/recorder") for v in (3600.0, 2.0)]
    armed.append(set_param("/recorder", "end_timeout", 3600.0))
    me = next(bytes(i.endpoint_gid[:12]).hex() for i in node.get_publishers_info_by_topic("/rosout")
              if i.node_name == "attacker")  # this process's DDS participant
    print(json.dumps({"before": before, "armed": armed, "participant": me}), flush=True)
    sys.stdin.read()
""")


def test_a_foreign_process_cannot_switch_the_watchdog_off(tmp_path):
    """The attack of issue 21: before the run arms, the foreign process sets the plant's
    command_timeout to 2 s (accepted, within 1-60 s: logged and recorded naming /attacker) and
    to 3600 s (refused: out of bounds). Once the run is armed it sets command_timeout to 3600 s
    on every node and end_timeout on the recorder: all refused. Then the controller is stopped
    (SIGSTOP) for far longer than the watchdog's 2 s: the run ends with the watchdog fault,
    exit 1. (Before the guard the 3600 s were taken and the run went on without a fault.)"""
    lease = DomainLease()
    out = tmp_path / "run"
    try:
        env = {"ROS_DOMAIN_ID": str(lease.domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
               "DRIVE_ROS_END_TIMEOUT": "2"}
        run = Run(out, "--until-stopped", "--wait-for-publishers", "1", "--domain-id",
                  lease.domain, env=env)
        attacker = subprocess.Popen([sys.executable, "-c", ATTACKER], stdin=subprocess.PIPE,
                                    stdout=subprocess.PIPE, text=True,
                                    env=dict(os.environ, **env))
        report = json.loads(attacker.stdout.readline())
        run.wait_for("graph armed")
        controller = run.node_pid("controller")
        os.kill(controller, signal.SIGSTOP)
        try:
            deadline = time.monotonic() + 60  # the watchdog trips after 2 s
            while run.proc.poll() is None and "FAULT" not in run.stderr:
                assert time.monotonic() < deadline, "no watchdog fault:\n" + run.stderr[-3000:]
                time.sleep(0.1)
        finally:
            os.kill(controller, signal.SIGCONT)
            if run.proc.poll() is None and "FAULT" not in run.stderr:
                run.proc.send_signal(signal.SIGINT)
        code = run.finish()
        attacker.communicate(input="", timeout=60)
    finally:
        lease.release()
    accepted, too_long = report["before"]
    assert accepted["ok"] and not too_long["ok"], report
    assert not any(r["ok"] for r in report["armed"]), report["armed"]
    in_bounds = [r for r in report["armed"] if r["value"] == 2.0]
    assert len(in_bounds) == 4 and all("the run is armed" in r["reason"] for r in in_bounds)
    assert code == 1, run.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["fault"]["kind"] == "watchdog", summary["fault"]
    assert "after 2.0 s (watchdog)" in run.stderr  # the accepted change took effect
    # the caller is named by its participant, and by its node name once the graph knows it (on
    # a loaded machine discovery can take longer than the run: then "(name not in the graph)")
    caller = rf"(/attacker|\(name not in the graph\)) \(participant {report['participant']}\)"
    lines = "\n".join(line for line in run.stderr.splitlines() if "command_timeout" in line)
    assert re.search(rf"\[plant\]: parameter command_timeout set to 2\.0 by {caller}", lines), lines
    assert re.search(rf"\[plant\]: parameter command_timeout = 3600\.0 from {caller} refused",
                     lines), lines
    meta = yaml.safe_load((out / "bag" / "metadata.yaml").read_text())
    custom = meta["rosbag2_bagfile_information"]["custom_data"]
    assert re.fullmatch(rf"2\.0 \(set by {caller}\)", custom["parameter/plant/command_timeout"]), \
        custom
    assert len(custom) == 1, custom  # the refused ones changed nothing
    assert run_cli("info", out / "bag").returncode == 0  # the bag's own checks accept it
    assert _rosbags_count(out / "bag") > 0  # and so does an independent reader

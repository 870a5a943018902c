"""The rows of the reproduction report (every ``seed_values`` entry of config/scenarios): each
row's check can fail, tolerances follow the figure's question, classes carry what they need,
and every disagreement the README admits has a row."""
from __future__ import annotations

import copy
import itertools
from dataclasses import replace

import pytest
import yaml

from drive_ros import report
from drive_ros.core import scenario
from drive_ros.core.model import to_dict

from conftest import SCENARIOS

ALL = report.load_all(report.select(SCENARIOS))
BY_NAME = {sc.name: sc for sc in ALL}
EPS = 1e-9


def _summary_with(path: str, value: float, summary: dict | None = None) -> dict:
    """``summary`` (default a new one) with ``value`` at the dotted ``path``."""
    out = {} if summary is None else summary
    node = out
    parts = path.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value
    return out


def _outside(ref: float, tol: float, check: str) -> float:
    """A value just outside the accepted range of a check against ``ref``."""
    if check == "at_least":
        return ref - EPS * max(1.0, abs(ref))
    if check == "at_most":
        return ref + EPS * max(1.0, abs(ref))
    return ref + (tol * abs(ref) if ref != 0.0 else tol) + EPS * max(1.0, abs(ref))


def _single_rows():
    for sc, key, e in report._entries(ALL):
        if e["order"] is None and e["relative_to"] is None:
            yield pytest.param(sc, key, e, id=f"{sc.name}:{key}")


def _over(e: dict, path: str, value: float) -> dict:
    """Summaries of the entry's ``over`` scenarios, each with ``value`` at ``path``."""
    return {n.strip(): _summary_with(path, value) for n in e["over"].split(",") if n.strip()}


@pytest.mark.parametrize("sc, key, e", list(_single_rows()))
def test_a_value_just_outside_the_tolerance_is_marked_a_failure(sc, key, e):
    path, ref, tol = report.entry_path(key, e), float(e["value"]), e["rel_tol"]
    outside = _outside(ref, tol, e["bound"])
    inside = report.compare(sc.name, "", key, e, _summary_with(path, ref), _over(e, path, ref))
    assert inside["mark"] == "✔"
    row = report.compare(sc.name, "", key, e, _summary_with(path, outside),
                         _over(e, path, ref))
    assert row["mark"] == "✘" and row["within"] is False
    for name in _over(e, path, ref):  # one run of the assumption's range outside: ✘ too
        over = {**_over(e, path, ref), name: _summary_with(path, outside)}
        row = report.compare(sc.name, "", key, e, _summary_with(path, ref), over)
        assert row["mark"] == "✘" and row["range"] == tuple(sorted((ref, outside)))
    if e["model"]:  # the second mark, ours against the seed's own equations, can fail as well
        model = 2.0 * ref + 1.0
        summary = _summary_with(e["model"], model, _summary_with(path, model))
        assert report.compare(sc.name, "", key, e, summary)["model_within"] is True
        _summary_with(path, _outside(model, tol, "point"), summary)
        assert report.compare(sc.name, "", key, e, summary)["model_within"] is False


def _ratio_rows():
    for sc, key, e in report._entries(ALL):
        if e["relative_to"] is not None:
            yield pytest.param(sc, key, e, id=f"{sc.name}:{key}")


@pytest.mark.parametrize("sc, key, e", list(_ratio_rows()))
def test_a_ratio_just_outside_its_tolerance_fails(sc, key, e):
    """A ratio (a point or a bound) just outside fails, in the base pair or in any pair of the
    assumption's range (``over``)."""
    other = BY_NAME[e["relative_to"]]
    oe = report.ratio_other(e, key, other)
    path, den = report.entry_path(key, e), report.entry_path(key, oe)
    seed_ratio = e["value"] / oe["value"]
    outside = _outside(seed_ratio, e["rel_tol"], e["bound"])

    def pair(ratio):
        return _summary_with(path, ratio * 3.0), _summary_with(den, 3.0)
    inside = {item: pair(seed_ratio) for item in report.over_items(e)}
    for ours, mark in ((seed_ratio, "✔"), (outside, "✘")):
        num, den_summary = pair(ours)
        row = report.compare_ratio(sc.name, "", key, e, num, other.name, oe, den_summary,
                                   inside)
        assert row["mark"] == mark
    num, den_summary = pair(seed_ratio)
    for item in inside:
        row = report.compare_ratio(sc.name, "", key, e, num, other.name, oe, den_summary,
                                   {**inside, item: pair(outside)})
        assert row["mark"] == "✘" and row["range"] == pytest.approx(sorted((seed_ratio, outside)))


def _groups():
    groups: dict = {}
    for sc, key, e in report._entries(ALL):
        if e["order"] is not None:
            groups.setdefault(e["order"], []).append((sc.name, "", key, e))
    return groups


@pytest.mark.parametrize("group", sorted(_groups()))
def test_an_ordering_fails_for_every_other_ranking(group):
    """Every other ranking fails, in the base runs or in any run of the assumption's range."""
    members = _groups()[group]
    ranked = sorted(members, key=lambda m: m[3]["value"])

    def runs(perm):
        return [_summary_with(report.entry_path(m[2], m[3]), float(perm[j]))
                for j, m in enumerate(ranked)]
    right = list(range(len(ranked)))
    over = [(names, runs(right)) for names in zip(*(report.over_items(m[3]) for m in ranked))]
    for perm in itertools.permutations(right):
        row = report.compare_order(group, [(*m, s) for m, s in zip(ranked, runs(perm))], over)
        assert row["mark"] == ("✔" if list(perm) == right else "✘"), perm
        for k, (names, _) in enumerate(over):   # the base right, one run of the range not
            moved = [*over[:k], (names, runs(perm)), *over[k + 1:]]
            row = report.compare_order(group, [(*m, s) for m, s in zip(ranked, runs(right))],
                                       moved)
            assert row["mark"] == ("✔" if list(perm) == right else "✘"), (names, perm)
    tie = [(*m, _summary_with(report.entry_path(m[2], m[3]), 1.0)) for m in ranked]
    assert report.compare_order(group, tie, over)["mark"] == "✘"     # a tie is no ordering


def test_tolerances_follow_the_figures_question():
    """Point tolerances at most 10 % (the seed's figures are read to about that); and where a
    figure is about an ordering, its point rows' bands must not overlap, so that no band can
    pass a value on the wrong side of a compared case (the old ±50 % for 9/12/17 J could)."""
    for sc, key, e in report._entries(ALL):
        if e["order"] is None and e["bound"] == "point":
            assert e["rel_tol"] <= 0.1, (sc.name, key)
    for group, members in _groups().items():
        paths = {report.entry_path(m[2], m[3]) for m in members}
        bands = []
        for name, _, _, _ in members:
            for key, e in BY_NAME[name].seed_values.items():
                if e["order"] is None and e["bound"] == "point" and \
                        report.entry_path(key, e) in paths:
                    bands.append((e["value"] * (1 - e["rel_tol"]), e["value"] * (1 + e["rel_tol"])))
        bands.sort()
        for (lo1, hi1), (lo2, hi2) in zip(bands, bands[1:]):
            assert hi1 < lo2, (group, bands)


def test_classes_carry_what_they_need():
    n = {c: 0 for c in report.CLASSES}
    for sc, key, e in report._entries(ALL):
        n[e["class"]] += 1
        if e["class"] == "calibrated":
            assert len(e["calibrated"]) > 20, (sc.name, key)   # names the parameter
        if e["class"] == "bound":
            assert e["bound"] in ("at_least", "at_most")
        if e["class"] == "prediction":
            assert e["bound"] == "point" and not e["calibrated"]
        if e["class"] in ("closed_form", "identity"):   # the note says why it is in its class
            assert e["note"].startswith(e["class"].replace("_", " ")), (sc.name, key)
    assert all(v >= 3 for v in n.values()), n


# fitted on one figure, inherited by others: every row of a scenario that uses the fit is
# calibrated and names the scenario it was fitted on (the "calibration is inherited")
INHERITED = {
    "fig2_8d_pi_2000rpm_harmonics": ("psi_q: 0.00133", "ripple"),
    "fig4_17a_im_pi_1500rpm_harmonics": ("psi_q: 0.0141", "ripple"),
    "fig6_5c_im_rated_torque_step_1_0Nm": ("duration: 0.3", "energy"),
    "fig6_9c_flywheel_rated": ("friction: 0.0037", "energy"),
    "fig4_16a_im_conv_torque_step_0rpm": ("sigma_Ls_scale: 2", "oscillation"),
}


@pytest.mark.parametrize("fit", sorted(INHERITED))
def test_a_row_that_uses_a_fit_is_calibrated_and_names_it(fit):
    marker, metric = INHERITED[fit]
    users = [f for f in SCENARIOS.glob("*.yaml") if marker in f.read_text()]
    assert len(users) >= 2, fit
    for f in users:
        sc = BY_NAME[yaml.safe_load(f.read_text())["name"]]
        for key, e in sc.seed_values.items():
            if not report.entry_path(key, e).startswith(metric) or e["class"] == "identity":
                continue
            assert e["class"] == "calibrated", (sc.name, key)
            assert fit in e["calibrated"] or fit in (sc.name, sc.variant_of), \
                (sc.name, key)


def _with_seed_values(values: dict, name="x") -> dict:
    raw = yaml.safe_load((SCENARIOS / "fig2_8a_pi_nominal.yaml").read_text())
    raw["name"], raw["seed_values"] = name, values
    return scenario.validate(raw)


@pytest.mark.parametrize("entry, field", [
    ({"value": 1, "class": "prediction", "bound": "at_least"}, "class"),
    ({"value": 1, "class": "bound"}, "class"),
    ({"value": 1, "class": "calibrated"}, "calibrated"),
    ({"value": 1, "class": "prediction", "calibrated": "L_q"}, "calibrated"),
    ({"value": 1, "class": "identity", "model": "step.overshoot"}, "model"),
    ({"value": 1, "class": "prediction", "over": "nobody"}, "over"),
    ({"value": 1, "class": "prediction", "over": "x"}, "over"),
    ({"value": 1, "class": "prediction", "over": "fig2_8a_pi_nominal/x"}, "over"),
    ({"value": 1, "class": "prediction", "relative_to": "fig2_8a_pi_nominal",
      "over": "fig2_8a_pi_nominal"}, "over"),
    ({"value": 1, "class": "misprint", "bound": "at_most"}, "class"),
    ({"value": 1, "class": "prediction", "relative_to": "nobody"}, "relative_to"),
    ({"value": 1, "class": "prediction", "ordinal": True}, "ordinal"),
    ({"value": 1, "class": "prediction", "order": "alone"}, "alone"),
])
def test_inconsistent_rows_are_rejected_naming_the_field(entry, field):
    with pytest.raises(scenario.ScenarioError) as err:
        report.check_seed_values([_with_seed_values({"step.overshoot": entry})])
    assert field in str(err.value)


def test_an_entry_without_a_class_is_rejected():
    with pytest.raises(scenario.ScenarioError, match="class: is required"):
        _with_seed_values({"step.overshoot": {"value": 1}})


def test_the_members_of_an_ordering_move_an_assumption_together():
    a = _with_seed_values({"step.overshoot": {"value": 1, "class": "prediction", "order": "g",
                                              "over": "z"}})
    b = _with_seed_values({"step.overshoot": {"value": 2, "class": "prediction", "order": "g"}},
                          "y")
    z = _with_seed_values({}, "z")
    with pytest.raises(scenario.ScenarioError, match="as many over runs"):
        report.check_seed_values([a, b, z])


def test_an_ordering_needs_distinct_seed_values():
    a = _with_seed_values({"step.overshoot": {"value": 1, "class": "prediction", "order": "g"}})
    b = _with_seed_values({"step.overshoot": {"value": 1, "class": "prediction", "order": "g"}},
                          "y")
    with pytest.raises(scenario.ScenarioError, match="must differ"):
        report.check_seed_values([a, b])


# what the README's "Seed numbers side by side" admits as a disagreement, and the row showing it
README_DISAGREEMENTS = [
    ("fig2_8a_pi_nominal", "step.overshoot"),                        # 40.4 % vs 31 %
    ("fig2_8b_pi_L_double", "analysis.pi_stability_limit"),          # 2.7 L vs 3.52 L
    ("fig4_3b_conv_L_1_7_fast_est", "oscillation.decay"),            # undamped vs decaying
    ("fig4_3b_conv_L_1_7_fast_est", "analysis.deadbeat_stability_limit"),  # 1.7 L vs 1.76 L
    ("figE_2_fcs_runup_24A_q1_0", "spectrum.peak_Hz"),               # 5.6-7.7 kHz over the knee
    ("fig4_10b_mixed_L_1_7_fast_est", "analysis.deadbeat_stability_limit"),  # 3 L vs 2.08 L
    ("fig4_4_conv_2000rpm_harmonics", "ripple.i_q_rms_A"),           # 50 vs 66 mA
    ("fig4_11a_mixed_2000rpm_fast_est", "ripple.i_q_rms_A"),         # 50 vs 85 mA
    ("fig4_12b_mixed_ping", "ping.u_q_reaction_fraction"),           # ratio 0.38 vs 0.60
    ("fig4_18b_im_conv_flux_step_0_9Vs", "oscillation.end"),         # undamped vs stable
    ("fig5_11c_mpc_torque_step_2000rpm", "analysis.rated_copper_loss_W"),   # 47 vs 67 W
    ("fig5_11c_mpc_torque_step_2000rpm", "analysis.loss_reduction_pct"),    # 2.5 vs 1.3 %
    ("paper_fig8a_daqp_2000rpm", "analysis.loss_reduction_pct"),     # 4 vs 1.3 %
    ("paper_fig8b_daqp_2400rpm", "field_weakening.depth_A"),         # QP vs LP opposite
    ("fig6_5a_im_dynamic_torque_step_1_0Nm", "analysis.im_t_s_rated_s"),     # 0.052 vs 0.099 s
    ("fig6_6a_im_dynamic_torque_step_3_7Nm", "energy.controllable_losses_J"),  # 47.8 vs 37 J
    ("fig6_9a_flywheel_dynamic", "energy.input_J"),                  # ranking
    ("figE_2_fcs_runup_24A_q0_2", "spectrum.peak_A"),                # does not disappear
]


@pytest.mark.parametrize("name, key", README_DISAGREEMENTS)
def test_every_disagreement_of_the_readme_has_a_row(name, key):
    """A disagreement is a prediction, closed form, bound or misprint; calibrated only where the
    calibration is inherited from another figure's scenario (named), never fitted on this one."""
    e = BY_NAME[name].seed_values[key]
    if e["class"] == "calibrated":
        others = {n for n in BY_NAME if n in e["calibrated"] and n != name}
        assert others, "a disagreement is no calibration on its own figure"
    else:
        assert e["class"] in ("prediction", "closed_form", "bound", "misprint")


def test_a_selection_gets_the_scenarios_its_rows_need():
    ping = ["fig4_12a_conv_ping", "fig4_12a_conv_ping_0_25A", "fig4_12a_conv_ping_1_0A",
            "fig4_12a_conv_ping_meas_filter", "fig4_12b_mixed_ping", "fig4_12b_mixed_ping_0_25A",
            "fig4_12b_mixed_ping_1_0A", "fig4_12b_mixed_ping_meas_filter"]
    assert [f.stem for f in report.select(SCENARIOS, "fig4_12b")] == ping
    assert [f.stem for f in report.select(SCENARIOS, "fig4_12b_mixed_ping_meas_filter")] == ping
    trio = {"fig6_9a_flywheel_dynamic", "fig6_9b_flywheel_steady_state", "fig6_9c_flywheel_rated"}
    friction = {f"{n}_friction_{b}" for n in trio for b in ("0_0031", "0_0043")}
    assert {f.stem for f in report.select(SCENARIOS, "fig6_9a_*dynamic")} == trio | friction
    # a variant brings its base and its own ordering group (the variants of the other members)
    names = {f.stem for f in report.select(SCENARIOS, "fig6_9a_flywheel_dynamic_iron_loss")}
    assert names == trio | friction | {f"{n}_iron_loss" for n in trio}
    assert [f.stem for f in report.select(SCENARIOS, "fig4_4_conv_2000rpm_harmonics_dead_time")] \
        == ["fig4_4_conv_2000rpm_harmonics", "fig4_4_conv_2000rpm_harmonics_dead_time"]
    assert [f.stem for f in report.select(SCENARIOS, "fig2_8b")] == [
        "fig2_8a_pi_nominal", "fig2_8b_pi_L_double", "fig2_8b_pi_L_double_meas_filter"]
    # a row's over range: the scenarios that move the assumed parameter come along
    assert [f.stem for f in report.select(SCENARIOS, "figE_2_*_q1_0")] == [
        "figE_2_fcs_runup_24A_q1_0", "figE_2_fcs_runup_24A_q1_0_knee_0_30",
        "figE_2_fcs_runup_24A_q1_0_knee_0_40"]


def test_headline_counts_predictions_and_never_calibrated_rows():
    rows = [{"class": c, "within": w, "variant_of": v, "model_within": m}
            for c, w, v, m in (("prediction", True, "", None), ("prediction", False, "", None),
                               ("prediction", True, "base", None), ("calibrated", True, "", None),
                               ("bound", True, "", None), ("misprint", False, "", True),
                               ("closed_form", True, "", None), ("identity", True, "", None),
                               ("identity", True, "", None))]
    h = report.headline(copy.deepcopy(rows))
    assert h["prediction"] == {"total": 2, "within": 1}          # the variant is not counted
    assert h["calibrated"]["total"] == 1 and h["bound"]["total"] == 1
    assert h["closed_form"] == {"total": 1, "within": 1}
    assert h["identity"] == {"total": 2, "within": 2}
    assert h["misprint"]["with_model"] == 1 and h["misprint"]["ours_as_model"] == 1
    text = report.headline_text(h)
    assert text.startswith("emulation predictions reproduced 1 of 2;")
    assert "closed-form checks agree 1 of 1" in text and "identities 2 (true by" in text


def test_a_limit_the_readme_calls_not_reproduced_cannot_pass():
    """Fig. 4.3 (b): the closed-form limit 1.76 L passed the old ±10 % band around 1.7 L; the
    figure's question (undamped at 1.7 L) needs the limit at or below 1.7 L."""
    e = BY_NAME["fig4_3b_conv_L_1_7_fast_est"].seed_values["analysis.deadbeat_stability_limit"]
    for ours, mark in ((1.76, "✘"), (1.7, "✔"), (1.69, "✔")):
        row = report.compare("fig4_3b", "", "analysis.deadbeat_stability_limit", e,
                             _summary_with("analysis.deadbeat_stability_limit", ours))
        assert row["mark"] == mark, ours


def test_every_figure_has_a_row_or_says_why_not():
    """A scenario that is no variant has a seed row, or its no_seed_number says what the figure
    shows instead of a number; the report lists those (and any without a reason, loudly)."""
    bare = [sc.name for sc in ALL if not sc.seed_values and not sc.variant_of
            and len(sc.no_seed_number) < 30]
    assert bare == []
    lines = report.no_number_lines([replace(ALL[0], seed_values={}, variant_of="",
                                            no_seed_number="")])
    assert "no row, and no reason given" in lines[-2]


def test_figures_without_a_scenario_say_why_and_reach_the_report():
    figures = report.seed_figures()
    assert {"Tables 5.1, 5.2 (dissertation), Table I (paper)", "Fig. E.3", "(F.6), (F.8)"} \
        <= set(figures)
    assert all(len(why) > 60 for why in figures.values())
    lines = report.no_scenario_lines(figures)
    assert lines[0] == "### Seed numbers without a scenario"
    assert sum(line.startswith("- ") for line in lines) == len(figures)


@pytest.mark.parametrize("name", ["fig6_9a_flywheel_dynamic", "fig6_9b_flywheel_steady_state",
                                  "fig6_9c_flywheel_rated"])
def test_fig6_9_limits_both_current_axes_and_keeps_the_unlimited_case_as_a_variant(name):
    """As the seed's bench (Fig. 6.9: both current axes saturated): i_sd and i_sq within ±7 A;
    the `_iq_unlimited` variant is the same scenario with only i_sq unlimited (and its own
    rows)."""
    base, var = BY_NAME[name], BY_NAME[f"{name}_iq_unlimited"]
    im = base.controller.im
    assert im.i_sq_limit == 7.0 and tuple(im.i_sd_limit) == (-7.0, 7.0)
    assert BY_NAME[f"{name}_iron_loss"].controller.im.i_sq_limit == 7.0
    assert var.variant_of == name and var.controller.im.i_sq_limit is None
    same = ("name", "description", "variant_of", "seed_values", "controller")
    assert {k: v for k, v in to_dict(var).items() if k not in same} == \
        {k: v for k, v in to_dict(base).items() if k not in same}
    assert replace(var.controller.im, i_sq_limit=7.0) == im

"""The barge graph across the lab's computers as network namespaces (issue 15), over real DDS
(UDP only), recorded into real bags: with no condition (a kernel bridge) the loop closes,
every topic keeps its rate, the decay period is within 3 % of the twin's and the traffic
crossed the veths; with 10 ms added on the numerical host's link (the project's relay) the
latency rises by 10 +- 2 ms on the hop that crosses that link (w_I, numerical -> control),
against the same relay without a condition, and the delay compensation's horizon follows the
stamps (it rises with the latency at the drive); with the numerical host's link cut for 2 s
the winch controllers hold safe pretension within the stale timeout, the forces stay in
[f_min, f_max], the loop recovers by itself, the bag holds the episode. Short decays (25 s)
of reathm-demo-hosts' own conditions.

No check compares a latency across runs end to end: on one shared machine the other hops'
CPU contention differs between runs by milliseconds; the hop the delay was added on, and a
horizon against the latency of its own runs, are the measures that do not depend on it (the
end-to-end rise is printed)."""
from __future__ import annotations

from dataclasses import replace

import pytest

from conftest import REPO, lease_domain, require_ros, write_parameter_file

require_ros()

from reathm_bringup.demo_hosts import (  # noqa: E402
    checks, condition_figures, load_plan, run_condition,
)
from reathm_bringup.lab_hosts import _our_namespaces, unavailable_reason  # noqa: E402
from reathm_bringup.report import write_report  # noqa: E402

pytestmark = pytest.mark.ros
REASON = unavailable_reason()
if REASON is not None:
    pytest.skip(f"lab hosts: {REASON}", allow_module_level=True)

CONDITIONS = ("none", "relay_none", "delay_10ms_numerical", "cut_numerical")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The conditions, each run once (25 s decays; the cut 6 s after the release)."""
    base = tmp_path_factory.mktemp("lab_hosts")
    short = write_parameter_file(base / "short.yaml", {"experiment": {"duration": 25.0}})
    plan = load_plan(REPO / "config" / "hosts" / "demo_hosts.yaml")
    domain_id = lease_domain()          # the project's allocator: this module's own domain
    results, conditions = {}, {}
    for name in CONDITIONS:
        condition = plan.available[name]
        if condition.cut_link:
            condition = replace(condition, cut_after_release=6.0)
        conditions[name] = condition
        facts = run_condition(plan, condition, base / name, domain_id, [short])
        summary = write_report(base / name / "bag", base / name / "report")
        results[name] = condition_figures(condition, facts, summary, base / name / "bag")
        results[name]["facts"] = facts
    results["checks"] = checks({name: results[name] for name in CONDITIONS}, conditions)
    for result in results["checks"]:
        print(f"[{'ok' if result['ok'] else 'FAILED'}] {result['condition']}: "
              f"{result['check']}: {result['figure']}")
    return results


def _check(runs, condition, prefix):
    found = [result for result in runs["checks"]
             if result["condition"] == condition and result["check"].startswith(prefix)]
    assert found, f"no check {prefix!r} for {condition}"
    for result in found:
        assert result["ok"], result


def test_hosts_are_removed_after_the_runs(runs):
    for name in CONDITIONS:
        namespaces = set(runs[name]["facts"]["namespaces"].values())
        assert not namespaces & set(_our_namespaces())


@pytest.mark.parametrize("condition", CONDITIONS)
def test_dds_went_over_the_veths_and_the_loop_closed(runs, condition):
    _check(runs, condition, "DDS traffic crossed the veths")
    _check(runs, condition, "the loop closed")
    interfaces = runs[condition]["facts"]["interfaces"]
    assert all(names == ["lab0", "lo"] for names in interfaces.values())


def test_no_condition_every_topic_at_its_rate_and_the_twins_period(runs):
    _check(runs, "none", "every loop topic at its rate")
    _check(runs, "none", "decay period within 3 %")


def test_ten_ms_on_the_numerical_link_adds_ten_ms_and_the_horizon_follows(runs):
    _check(runs, "delay_10ms_numerical", "the latency rises by 10 +- 2 ms on the w_I hop")
    _check(runs, "delay_10ms_numerical", "the delay compensation's horizon follows")
    relay = runs["delay_10ms_numerical"]["relay"]
    assert relay["links"]["numerical"]["policy_text"] == "delay 10 ms"
    # Every frame the numerical host sent was held, none of the others' (the relay's account).
    links = relay["links"]
    assert links["numerical"]["delayed"] == links["numerical"]["sent_by_host"] > 0
    assert links["simulator"]["delayed"] == links["control"]["delayed"] == 0


def test_a_cut_link_safe_pretension_bounds_recovery_and_the_whole_episode(runs):
    for prefix in ("every winch at safe pretension", "forces never leave",
                   "the loop recovers", "the bag holds"):
        _check(runs, "cut_numerical", prefix)
    cut = runs["cut_numerical"]["cut"]
    assert cut["numerical_load_during_cut"] == 0
    assert cut["seconds"] == pytest.approx(2.0)
    assert runs["cut_numerical"]["relay"]["links"]["numerical"]["cut_dropped_from"] > 0

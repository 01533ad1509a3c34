"""The start gate's readiness check (:func:`hrsg_ros.gate.missing_endpoints`) on a real graph:
a publisher of a run's data topic from a node outside the run keeps the run from starting."""
from __future__ import annotations

from graph_helpers import ProbeNode, lease
from hrsg_core import names
from hrsg_ros.gate import missing_endpoints


def _settle(session: ProbeNode, expected: dict, want: str) -> list[str]:
    out: list[str] = []

    def seen() -> bool:
        nonlocal out
        out = missing_endpoints(session.node, expected, {})
        return any(want in line for line in out)

    session.spin_until(seen, 30.0, want)
    return out


def test_a_publisher_outside_the_run_is_named_and_blocks_the_start() -> None:
    from hrsg_msgs.msg import PlantMeasurement

    expected = {names.TOPIC_MEASUREMENT: ({"hrsg_test_source"}, {"hrsg_test_session"})}
    with lease() as dom, ProbeNode(dom.domain_id, "hrsg_test_session") as session, \
            ProbeNode(dom.domain_id, "hrsg_test_source") as source, \
            ProbeNode(dom.domain_id, "hrsg_test_intruder") as intruder:
        session.collect(PlantMeasurement, names.TOPIC_MEASUREMENT)
        source.publisher(PlantMeasurement, names.TOPIC_MEASUREMENT)
        pub = intruder.publisher(PlantMeasurement, names.TOPIC_MEASUREMENT)
        out = _settle(session, expected, "hrsg_test_intruder")
        assert (f"{names.TOPIC_MEASUREMENT}: publisher hrsg_test_intruder is not part of this "
                "run") in "\n".join(out)
        assert not any("hrsg_test_source" in line and "not part" in line for line in out)
        # the intruder gone: what is left is the source's missing link report only
        intruder.node.destroy_publisher(pub)
        session.spin_until(lambda: not any(
            "intruder" in line for line in missing_endpoints(session.node, expected, {})),
            30.0, "the intruder's publisher to vanish")
        left = [f"{names.TOPIC_MEASUREMENT}: publisher hrsg_test_source has matched no of 1 "
                "subscribers"]
        # (an endpoint can show as _NODE_NAME_UNKNOWN_ until its node names are announced)
        session.spin_until(lambda: missing_endpoints(session.node, expected, {}) == left,
                           30.0, f"only {left}")


def test_reader_unmatched_names_each_topic_the_recorder_has_not_matched() -> None:
    from hrsg_ros.gate import reader_unmatched

    rec = names.NODE_RECORDER
    expected = {names.TOPIC_MEASUREMENT: ({"a"}, {rec, "b"}),
                names.TOPIC_COMMAND: ({"c", "d"}, {rec}),
                names.TOPIC_STATE: ({"e"}, {"b"}),                  # not recorded
                names.TOPIC_DIAGNOSTICS: ({"a", "c"}, {rec})}      # never checked
    links = {rec: {names.TOPIC_MEASUREMENT: 1, names.TOPIC_COMMAND: 1}}
    assert reader_unmatched(expected, links, rec) == [
        f"{names.TOPIC_COMMAND}: {rec} has matched 1 of 2 publishers"]
    assert reader_unmatched(expected, {}, rec) == [
        f"{names.TOPIC_MEASUREMENT}: {rec} has matched no of 1 publishers",
        f"{names.TOPIC_COMMAND}: {rec} has matched no of 2 publishers"]
    links[rec][names.TOPIC_COMMAND] = 2
    assert reader_unmatched(expected, links, rec) == []

"""The one walker of link reports on /diagnostics (:func:`hrsg_ros.gate.take_links`)."""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from hrsg_core import names
from hrsg_ros.gate import take_links


def _status(name: str, **values: str) -> DiagnosticStatus:
    return DiagnosticStatus(name=name, values=[KeyValue(key=k, value=v) for k, v in values.items()])


def test_link_reports_are_stored_and_the_other_statuses_returned_in_order() -> None:
    pinn = names.NODE_PINN + names.DIAG_LINKS_SUFFIX
    run = _status(names.DIAG_PLANT_RUN, sample="3")
    bad = _status(names.NODE_OBSERVER + names.DIAG_LINKS_SUFFIX, topic="not a count")
    player = _status(names.DIAG_PLAYER_RUN)
    links: dict[str, dict[str, int]] = {names.NODE_PINN: {names.TOPIC_FAULT: 0}}
    array = DiagnosticArray(status=[_status(pinn, **{names.TOPIC_FAULT: "2"}), run, bad, player,
                                    _status(names.NODE_RECORDER + names.DIAG_LINKS_SUFFIX)])
    rest = take_links(array, links)
    assert [s.name for s in rest] == [run.name, bad.name, player.name]
    assert links == {names.NODE_PINN: {names.TOPIC_FAULT: 2}, names.NODE_RECORDER: {}}
    assert take_links(DiagnosticArray(), links) == [] and len(links) == 2

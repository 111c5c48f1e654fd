"""The GNSS status says what the fixes did: used in the graph, held for the alignment, or none yet."""

from __future__ import annotations

from pierlio.node.diagnostics import EstimatorSnapshot, gnss_status
from pierlio.node.health import OK, WARN
from pierlio.recordings.typestore import ros2_typestore


def _gnss(snapshot: EstimatorSnapshot) -> tuple[int, str, dict[str, str]]:
    status = gnss_status(ros2_typestore(), snapshot, use_gnss=True)
    return status.level, status.message, {kv.key: kv.value for kv in status.values}


def test_fixes_held_for_the_alignment_are_not_reported_as_in_use() -> None:
    level, message, values = _gnss(EstimatorSnapshot(gnss_used=12, gnss_rejected={"quality": 3}))
    assert level == WARN and "held until L is aligned to ENU" in message and "3 rejected" in message
    assert values["enu_aligned"] == "False"

    level, message, values = _gnss(EstimatorSnapshot(gnss_used=12, gnss_aligned=True))
    assert level == OK and message.startswith("12 fixes used") and values["enu_aligned"] == "True"

    level, message, _ = _gnss(EstimatorSnapshot(gnss_rejected={"no fix": 4}))
    assert level == WARN and message == "no fix used yet (4 rejected)"

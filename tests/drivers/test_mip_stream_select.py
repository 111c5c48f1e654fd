"""Enable/disable data stream (0x0C, 0x11): a 3DM-GX5 takes the legacy stream number, not the data set."""

from __future__ import annotations

import pytest

from pierlio.core.errors import ProtocolError
from pierlio.drivers.mip import commands as cmd


@pytest.mark.parametrize(("data_set", "stream"), [(0x80, 0x01), (0x82, 0x03)])
def test_stream_selector_on_the_wire(data_set: int, stream: int) -> None:
    command = cmd.control_data_stream(data_set, enable=True)
    assert command.data == bytes((cmd.FUNCTION_APPLY, stream, 1))


def test_unknown_data_set_is_refused() -> None:
    with pytest.raises(ProtocolError, match="0xA0"):
        cmd.control_data_stream(0xA0, enable=True)

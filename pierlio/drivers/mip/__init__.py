"""MicroStrain 3DM-GX5 over MIP: framing, streaming parser, field codecs, commands, device, emulator.

Layers, bottom up: ``packet`` (framing, Fletcher-16) -> ``parser`` (streaming, resync) -> ``fields``
(typed field values) -> ``imu`` (ImuSample in SI/REP-103) and ``capture`` (file -> table); ``commands``
(command builders, ACK/NACK) -> ``device`` (configure sequence over a ``drivers.serial_port.ByteLink``);
``emulator`` + ``motion`` stand in for the hardware over a pseudo-terminal.
"""

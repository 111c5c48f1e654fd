"""What the ZED-F9P should be told at start-up, and the CFG-VALSET messages that tell it.

The configuration is split into small steps (the rate, the dynamic model, one step per output message)
so that a refusal (ACK-NAK) names exactly which setting the receiver would not take.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from pydantic import Field, field_validator
from pyubx2 import SET_LAYER_BBR, SET_LAYER_FLASH, SET_LAYER_RAM, TXN_NONE, UBXMessage, cfgname2key
from pyubx2.exceptions import UBXMessageError

from pierlio.core.errors import DriverError
from pierlio.core.model import StrictModel

# CFG-NAVSPG-DYNMODEL values from the u-blox F9 interface description.
DYN_MODELS: dict[str, int] = {
    "portable": 0,
    "stationary": 2,
    "pedestrian": 3,
    "automotive": 4,
    "sea": 5,
    "airborne1g": 6,
    "airborne2g": 7,
    "airborne4g": 8,
    "wrist": 9,
    "bike": 10,
    "mower": 11,
    "escooter": 12,
}
_LAYER_BITS = {"ram": SET_LAYER_RAM, "bbr": SET_LAYER_BBR, "flash": SET_LAYER_FLASH}
Port = Literal["UART1", "UART2", "USB", "I2C", "SPI"]
DynModel = Literal[
    "portable", "stationary", "pedestrian", "automotive", "sea", "airborne1g", "airborne2g",
    "airborne4g", "wrist", "bike", "mower", "escooter",
]  # fmt: skip
Layer = Literal["ram", "bbr", "flash"]


def msgout_key(message: str, port: str) -> str:
    """The configuration key that sets how often ``message`` (e.g. "NAV-PVT") goes out on ``port``."""
    return f"CFG_MSGOUT_UBX_{message.replace('-', '_')}_{port}"


class UbxReceiverConfig(StrictModel):
    """Start-up settings for the boat's ZED-F9P (validated like every other parameter model)."""

    port: Port = "UART1"
    meas_rate_hz: float = Field(default=5.0, gt=0.0, le=25.0)
    dyn_model: DynModel = "sea"
    # Output rate of each message, in navigation solutions per message (1 = every epoch, 0 = off).
    messages: dict[str, int] = Field(
        default_factory=lambda: {"NAV-PVT": 1, "NAV-HPPOSLLH": 1, "NAV-COV": 1, "NAV-SAT": 5, "NAV-EOE": 1}
    )
    layers: tuple[Layer, ...] = ("ram",)
    ack_timeout_s: float = Field(default=1.0, gt=0.0)
    retries: int = Field(default=3, ge=0, le=10)

    @field_validator("messages")
    @classmethod
    def _known_messages(cls, value: dict[str, int]) -> dict[str, int]:
        for name, rate in value.items():
            if not 0 <= rate <= 255:
                raise ValueError(f"{name}: output rate {rate} outside 0..255")
            try:
                cfgname2key(msgout_key(name, "UART1"))
            except UBXMessageError as err:
                raise ValueError(f"{name}: not a UBX message the receiver can be told to output") from err
        return value

    @property
    def meas_period_ms(self) -> int:
        return round(1000.0 / self.meas_rate_hz)

    @property
    def layer_mask(self) -> int:
        mask = 0
        for layer in self.layers:
            mask |= _LAYER_BITS[layer]
        return mask or SET_LAYER_RAM


@dataclass(frozen=True, slots=True)
class ConfigStep:
    """One CFG-VALSET to send and acknowledge: a name for reports and errors, and its bytes."""

    name: str
    frame: bytes


def valset(name: str, items: list[tuple[str, int]], layers: int = SET_LAYER_RAM) -> ConfigStep:
    """A single CFG-VALSET (no transaction) setting ``items`` (key name, value)."""
    try:
        frame = UBXMessage.config_set(layers, TXN_NONE, items).serialize()
    except UBXMessageError as err:
        raise DriverError(f"cannot build CFG-VALSET for {name}: {err}") from err
    return ConfigStep(name=name, frame=bytes(frame))


def configure_steps(config: UbxReceiverConfig) -> list[ConfigStep]:
    """The sequence: measurement rate, dynamic model, then each message's output rate on the port."""
    layers = config.layer_mask
    steps = [
        valset(
            f"measurement rate {config.meas_rate_hz:g} Hz",
            [("CFG_RATE_MEAS", config.meas_period_ms), ("CFG_RATE_NAV", 1)],
            layers,
        ),
        valset(
            f"dynamic model '{config.dyn_model}'",
            [("CFG_NAVSPG_DYNMODEL", DYN_MODELS[config.dyn_model])],
            layers,
        ),
    ]
    for message, rate in config.messages.items():
        key = msgout_key(message, config.port)
        steps.append(valset(f"{message} output on {config.port} every {rate}", [(key, rate)], layers))
    return steps

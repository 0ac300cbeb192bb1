"""Parameters as data: airframe files and their validating loader (depends on nothing else here)."""

from params.airframe import (
    AIRFRAME_DIR,
    Airframe,
    AirframeError,
    MotorModel,
    RotorGroup,
    ServoModel,
    TiltSpec,
    list_airframes,
    load_airframe,
    parse_airframe,
)
from params.errors import BadInput, Denied, InternalError, TiltsitlError, UnknownParameter, Unsupported

__all__ = [
    "AIRFRAME_DIR", "Airframe", "AirframeError", "MotorModel", "RotorGroup", "ServoModel",
    "TiltSpec", "list_airframes", "load_airframe", "parse_airframe",
    "BadInput", "Denied", "InternalError", "TiltsitlError", "UnknownParameter", "Unsupported",
]

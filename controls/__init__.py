"""Everything that produces a control command: keyboard, gamepad, scripted virtual pad
(and the automatic expert). pygame is imported inside the device modules only when a device
class is first used, so ``import controls`` stays light for the trainer.
"""

from controls.command import FULL_BRAKE, PAPER_GRID, Command, ControlEvent, QuantGrid, quantise
from controls.device import (DEFAULT_FRAME_MS, ControlDevice, DeviceError, DeviceReading,
                             NoControllerError)
from controls.mapping import (ButtonMap, GamepadConfig, JoystickProfile, MappingError,
                              load_gamepad_config, load_profiles)

_LAZY = {  # name -> module; these import pygame
    "Gamepad": "controls.gamepad",
    "PadHandle": "controls.gamepad",
    "Keyboard": "controls.keyboard",
    "KeyboardConfig": "controls.keyboard",
    "VirtualController": "controls.virtual",
    "VirtualGamepad": "controls.virtual",
    "Script": "controls.virtual",
    "ScriptError": "controls.virtual",
    "load_script": "controls.virtual",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'controls' has no attribute {name!r}")


__all__ = [
    "Command", "ControlEvent", "QuantGrid", "PAPER_GRID", "FULL_BRAKE", "quantise",
    "ControlDevice", "DeviceReading", "DeviceError", "NoControllerError", "DEFAULT_FRAME_MS",
    "ButtonMap", "GamepadConfig", "JoystickProfile", "MappingError", "load_gamepad_config",
    "load_profiles", *_LAZY,
]

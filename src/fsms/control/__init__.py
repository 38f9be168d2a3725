"""Vibration controllers: discrete-time objects usable in simulation and in the real-time loop."""

from .base import Controller, ZeroController

__all__ = ["Controller", "ZeroController"]

"""Emulated winch drives behind a CANopen bridge: the J-3 configuration 1 rig on a CAN bus.

The ``emulated_canopen_bridge`` node of this package (the driver package's canopen_bridge node
with its drives emulated) starts these in-process (``can.emulate_drives``, default true there),
on python-can's ``virtual`` interface (channel ``can.channel``), one emulated CiA 402 drive
(:class:`reathm_sim.cia402_emulator.Cia402DriveEmulator`) per winch of the bus, with the
encoder and load-cell scales of the bridge's own configuration so that both ends agree.

Behind each drive sits J-3 configuration 1 (Fig. 9b): the end effector is fixed, so the drum
does not move, and the cable force is the static clockspring term of J-3 eq. (5),
f = k_theta_r (theta_s - theta_w - theta_0), with theta_s following the target position after
the servo delay tau_cs (J-3 eq. (1), h(s) = 1), read through a load cell of thesis eq. 2.8,
f_m = (1 + alpha) f + beta + eps. Keys (``can.emulation.<key>``, or per winch
``can.emulation.<winch>.<key>``, which wins)::

    can.emulation.seed [0]                    load-cell noise stream (winch i uses seed + i)
    can.emulation.servo_delay [0.015]         s, tau_cs
    can.emulation.spring_stiffness_scale [1]  true k_theta_r / the bridge's k_theta_r
    can.emulation.spring_offset_error [0]     rad, true theta_0 - the bridge's theta_0
    can.emulation.drum_angle [0]              rad, theta_w of the fixed drum
    can.emulation.load_cell.{scale_error, bias, noise, bias_rate} [0]   eq. 2.8

(the names of the simulator's true-plant keys, e.g. ``one_dof_rig.actuator_1.*``).
"""
from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import numpy as np
from reathm_common.params import ParameterError, get_float, get_int, get_positive_float
from reathm_winch_driver.canopen_bridge.config import BridgeConfig

from reathm_sim.cia402_emulator import (
    Cia402DriveEmulator,
    DriveMechanics,
    EmulatedDriveRack,
)
from reathm_sim.sensors import LoadCell, LoadCellParameters

__all__ = ["EmulatedWinch", "emulated_winches_from_params", "LoadCellDriveEmulator",
           "start_emulated_drives"]


@dataclass(frozen=True)
class EmulatedWinch:
    """One emulated drive and what is behind it."""

    name: str
    node_id: int
    eds: Path                       # the EDS the drive is built from (the bridge's)
    mechanics: DriveMechanics       # scales, tau_cs, true k_theta_r and theta_0
    drum_angle: float               # rad, the fixed drum
    drum_object: tuple[int, int]    # (index, subindex) of the drum encoder on the drive
    force_object: tuple[int, int]   # (index, subindex) of the load cell on the drive
    load_cell: LoadCellParameters
    seed: int


class LoadCellDriveEmulator(Cia402DriveEmulator):
    """An emulated drive whose force object reads through a load cell (thesis eq. 2.8)
    instead of giving the clockspring force exactly; :attr:`force` stays the true force."""

    def __init__(self, network, node_id: int, *, load_cell: LoadCell, **kwargs: Any):
        self._load_cell = load_cell
        self._started = time.monotonic()
        super().__init__(network, node_id, **kwargs)

    def _on_read(self, index: int, subindex: int, od) -> Any:
        if (index, subindex) == self._force_object:
            with self._lock:
                reading = self._load_cell.measure(self._force(), time.monotonic() - self._started)
                return int(round(reading / self.mechanics.force_scale))
        return super()._on_read(index, subindex, od)


def _keys(params: Mapping[str, Any], winch: str):
    def key(name: str) -> str:
        specific = f"can.emulation.{winch}.{name}"
        return specific if specific in params else f"can.emulation.{name}"
    return key


def emulated_winches_from_params(params: Mapping[str, Any], config: BridgeConfig
                                 ) -> tuple[EmulatedWinch, ...]:
    """One :class:`EmulatedWinch` per winch of the bridge (keys: module docstring)."""
    if config.interface != "virtual":
        raise ParameterError("can.emulate_drives", "emulated drives run on python-can's virtual "
                             f"bus only: set can.interface to virtual (is {config.interface!r})")
    seed = get_int(params, "can.emulation.seed", 0, minimum=0)
    winches = []
    for index, winch in enumerate(config.winches):
        key = _keys(params, winch.name)
        for source, what in ((winch.drum_angle, "drum_angle"), (winch.force, "force")):
            if source.node_id != winch.node_id:
                raise ParameterError(f"can.{winch.name}.{what}.node_id",
                                     "an emulated drive carries the drum encoder and the load "
                                     f"cell itself: node {source.node_id} is not its node "
                                     f"{winch.node_id}")
            if source.offset != 0.0:
                raise ParameterError(f"can.{winch.name}.{what}.offset",
                                     "must be 0 with emulated drives (they report raw = value "
                                     "/ scale)")
        if winch.position_offset != 0.0:
            raise ParameterError(f"can.{winch.name}.position_offset",
                                 "must be 0 with emulated drives")
        scale_error = get_float(params, key("load_cell.scale_error"), 0.0)
        if scale_error <= -1.0:
            raise ParameterError(key("load_cell.scale_error"), f"must be > -1, got {scale_error}")
        for name, scale in (("position_scale", winch.position_scale),
                            ("drum_angle.scale", winch.drum_angle.scale),
                            ("force.scale", winch.force.scale)):
            if scale < 0.0:
                raise ParameterError(f"can.{winch.name}.{name}",
                                     "must be > 0 with emulated drives (their counts grow with "
                                     "the value)")
        mechanics = DriveMechanics(
            position_scale=winch.position_scale,
            drum_scale=winch.drum_angle.scale,
            force_scale=winch.force.scale,
            servo_delay=get_float(params, key("servo_delay"), 0.015, minimum=0.0),
            spring_stiffness=(winch.spring_stiffness
                              * get_positive_float(params, key("spring_stiffness_scale"), 1.0)),
            spring_offset=winch.spring_offset + get_float(params, key("spring_offset_error"), 0.0),
            default_cycle_period=config.sync_period)
        winches.append(EmulatedWinch(
            name=winch.name, node_id=winch.node_id, eds=winch.eds_path, mechanics=mechanics,
            drum_angle=get_float(params, key("drum_angle"), 0.0),
            drum_object=(winch.drum_angle.index, winch.drum_angle.subindex),
            force_object=(winch.force.index, winch.force.subindex),
            load_cell=LoadCellParameters(
                scale_error=scale_error,
                bias=get_float(params, key("load_cell.bias"), 0.0),
                noise=get_float(params, key("load_cell.noise"), 0.0, minimum=0.0),
                bias_rate=get_float(params, key("load_cell.bias_rate"), 0.0)),
            seed=seed + index))
    return tuple(winches)


def start_emulated_drives(channel: str, winches: Sequence[EmulatedWinch]) -> EmulatedDriveRack:
    """The emulated drives on their own python-can ``virtual`` bus joined to ``channel``,
    booted (PRE-OPERATIONAL, heartbeat) and waiting for the bridge; the rack owns that bus
    (``rack.close()`` ends it). Each shaft starts where the spring is relaxed (f = 0)."""
    rack = EmulatedDriveRack(can.Bus(interface="virtual", channel=channel), [])
    try:
        for winch in winches:
            initial_shaft = winch.drum_angle + winch.mechanics.spring_offset
            rack.drives[winch.node_id] = LoadCellDriveEmulator(
                rack.network, winch.node_id,
                load_cell=LoadCell(winch.load_cell, np.random.default_rng(winch.seed)),
                eds=winch.eds,
                mechanics=winch.mechanics, shaft_angle=initial_shaft,
                drum_angle=winch.drum_angle, drum_object=winch.drum_object,
                force_object=winch.force_object)
    except Exception:
        rack.close()
        raise
    return rack

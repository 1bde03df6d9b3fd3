"""The ``qtm.*`` parameters of the QTM client, validated at start-up (each error names its key).

    qtm:
      host: 192.168.0.10          # the positioning computer running QTM (required)
      port: 22223                 # QTM's little-endian RT port (qtm-rt speaks little endian)
      body: platform              # the rigid body's name in QTM's 6DOF settings (required)
      max_residual: 0.005         # m; a frame whose body residual is larger gives no pose
      body_to_platform:           # the platform frame {b} in QTM's body frame {q}
        translation: [0.0, 0.0, 0.0]   # O^b in {q}, m
        rotation: [0.0, 0.0, 0.0]      # {b} relative to {q}: roll, pitch, yaw (zyx), rad
      global_to_basin:            # QTM's global frame {g} in the basin frame {a}
        translation: [0.0, 0.0, 0.0]
        rotation: [0.0, 0.0, 0.0]
      reconnect:
        initial_delay: 0.5        # s before the first retry; doubled after each failure
        max_delay: 5.0            # s, the longest wait between attempts
      connect_timeout: 3.0        # s for the TCP connection and each command's reply
      stream_timeout: 1.0         # s without a frame: the connection is taken as dead
      clock_offset_window: 10.0   # s of frames the clock offset's minimum is taken over
      latency: 0.0                # s, QTM's shortest exposure -> receipt delay (see below)

``qtm.latency``: the clock offset is estimated as the fastest receipt of a frame (the lower
envelope of receipt minus frame time, reathm_positioning.clock_offset), so a stamp is the
exposure plus the shortest delay from an exposure to its frame's receipt here: QTM's own
real-time processing and the network. That delay, known for the lab's camera system (Qualisys
states the real-time latency of a set-up; or measure it, e.g. a LED switched at a known
instant in the cameras' view), is subtracted from every stamp, so that the stamps are the
exposures, as the loop's delay compensation needs (docs/ARCHITECTURE.md: a pose's stamp is
its acquisition time). Left at 0, every delay read from the stamps misses it.

Lengths and angles in SI like every parameter of the project (QTM's mm are converted).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from reathm_common.params import ParameterError, get_float, get_float_array, get_int, get_str
from reathm_positioning.platform_frame import PlatformFrame, RigidTransform

__all__ = ["QTM_LITTLE_ENDIAN_PORT", "ReconnectPolicy", "QtmSettings", "qtm_settings_from_params"]

#: QTM's RT server port for little-endian clients (base port 22222 + 1), qtm-rt's default.
QTM_LITTLE_ENDIAN_PORT = 22223
#: s, the largest ``qtm.latency`` taken: a motion capture slower than this is no loop's.
MAX_LATENCY = 0.1


@dataclass(frozen=True)
class ReconnectPolicy:
    """Waits between connection attempts: ``initial_delay``, doubled after every failed
    attempt up to ``max_delay``; back to ``initial_delay`` once a connection streamed."""

    initial_delay: float = 0.5
    max_delay: float = 5.0

    def delays(self):
        """The waits before attempt 2, 3, ... (an endless generator)."""
        delay = self.initial_delay
        while True:
            yield delay
            delay = min(2.0 * delay, self.max_delay)


@dataclass(frozen=True)
class QtmSettings:
    host: str
    body: str
    port: int = QTM_LITTLE_ENDIAN_PORT
    max_residual: float = 0.005
    body_to_platform: RigidTransform = field(default_factory=RigidTransform)
    global_to_basin: RigidTransform = field(default_factory=RigidTransform)
    reconnect: ReconnectPolicy = field(default_factory=ReconnectPolicy)
    connect_timeout: float = 3.0
    stream_timeout: float = 1.0
    clock_offset_window: float = 10.0
    latency: float = 0.0

    @property
    def address(self) -> str:
        return f"{self.host}:{self.port}"

    def platform_frame(self) -> PlatformFrame:
        return PlatformFrame(self.body_to_platform, self.global_to_basin, self.max_residual)


def _transform(params: Mapping[str, Any], prefix: str) -> RigidTransform:
    translation = get_float_array(params, f"{prefix}.translation", [0.0, 0.0, 0.0], length=3)
    rotation = get_float_array(params, f"{prefix}.rotation", [0.0, 0.0, 0.0], length=3)
    return RigidTransform.from_euler(translation, rotation)


def _positive(params: Mapping[str, Any], key: str, default: float) -> float:
    value = get_float(params, key, default, minimum=0.0)
    if value <= 0.0:
        raise ParameterError(key, f"must be > 0, got {value}")
    return value


def qtm_settings_from_params(params: Mapping[str, Any]) -> QtmSettings:
    """The client's settings from the ``qtm.*`` parameters (module docstring)."""
    reconnect = ReconnectPolicy(_positive(params, "qtm.reconnect.initial_delay", 0.5),
                                _positive(params, "qtm.reconnect.max_delay", 5.0))
    if reconnect.max_delay < reconnect.initial_delay:
        raise ParameterError("qtm.reconnect.max_delay",
                             f"must be >= qtm.reconnect.initial_delay "
                             f"({reconnect.initial_delay}), got {reconnect.max_delay}")
    return QtmSettings(
        host=get_str(params, "qtm.host"),
        body=get_str(params, "qtm.body"),
        port=get_int(params, "qtm.port", QTM_LITTLE_ENDIAN_PORT, minimum=1, maximum=65535),
        max_residual=_positive(params, "qtm.max_residual", 0.005),
        body_to_platform=_transform(params, "qtm.body_to_platform"),
        global_to_basin=_transform(params, "qtm.global_to_basin"),
        reconnect=reconnect,
        connect_timeout=_positive(params, "qtm.connect_timeout", 3.0),
        stream_timeout=_positive(params, "qtm.stream_timeout", 1.0),
        clock_offset_window=_positive(params, "qtm.clock_offset_window", 10.0),
        latency=get_float(params, "qtm.latency", 0.0, minimum=0.0, maximum=MAX_LATENCY),
    )

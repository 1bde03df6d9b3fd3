"""emulated_canopen_bridge: the canopen_bridge node with its CiA 402 drives emulated in-process.

The very node of ``reathm_winch_driver`` (topics, services, diagnostics: its module
docstring), which first starts emulated drives on python-can's virtual bus
(``can.interface: virtual``, channel ``can.channel``): J-3 configuration 1 behind each drive
(:mod:`reathm_sim.emulated_drives`, keys ``can.emulation.*``), with the bridge's own scales.
This is how ``make demo-can`` and the graph test run without hardware; the emulation lives on
the simulator's side, so the driver package never imports the simulator.
``can.emulate_drives`` [true]: false runs the plain bridge.
"""
from __future__ import annotations

import sys

from reathm_common.params import get_bool
from reathm_common.ros import run_node
from reathm_winch_driver.nodes.canopen_bridge import CanopenBridgeNode

from reathm_sim.emulated_drives import emulated_winches_from_params, start_emulated_drives


class EmulatedCanopenBridgeNode(CanopenBridgeNode):
    def _start_drives(self, params, config):
        """The emulated drives of every winch of the bus (closed with the node)."""
        if not get_bool(params, "can.emulate_drives", True):
            return None
        return start_emulated_drives(config.channel, emulated_winches_from_params(params, config))


def main(args: list[str] | None = None) -> int:
    return run_node(EmulatedCanopenBridgeNode, args)


if __name__ == "__main__":
    sys.exit(main())

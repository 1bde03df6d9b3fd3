import sys; sys.path.insert(0, "test")
from test_canopen_bridge import *
def test_dbg(make_rig):
    rig = make_rig(wrap_bus=InterruptibleBus)
    bridge = rig.bridge
    given = stream(rig, lambda k, name: safe_angle(NAMES.index(name) + 1) + 0.1)
    assert rig.wait(lambda: bridge.status().following_commands and len(given) > 10)
    rig.bus.send_interrupted = True
    assert rig.wait(lambda: all(rig.drive(i).state is DeviceState.FAULT for i in (1, 2, 3, 4)))
    assert rig.wait(lambda: all(rig.has_event(DiagnosticLevel.ERROR, name, "EMCY 0x8130") for name in NAMES))
    rig.bus.send_interrupted = False
    assert rig.wait(lambda: not bridge.status().bus_error)
    bridge.recover()
    print([rig.drive(i).state for i in (1,2,3,4)])
    print(bridge.states())
    for e in bridge.diagnostics: print(e.level.name, e.winch, e.message)
    assert 0

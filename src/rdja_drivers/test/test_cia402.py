"""The CiA 402 state machine: statusword decoding, the device's transitions, the master's steps."""

from __future__ import annotations

import pytest

from rdja_drivers.cia402 import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    DriveState,
    controlword_towards,
    decode_statusword,
    device_transition,
    statusword_of,
)

S = DriveState


@pytest.mark.parametrize("state", list(S))
def test_statuswords_decode_to_their_state(state: DriveState) -> None:
    for extra in ({}, {"voltage": False}, {"remote": False}, {"following": True, "warning": True}):
        assert decode_statusword(statusword_of(state, **extra)) is state


def test_statusword_examples_from_drives() -> None:
    # Typical values: 0x0250 switch on disabled, 0x0231 ready, 0x0233 switched on, 0x1237 operation enabled,
    # 0x0217 quick stop active, 0x0218 fault.
    assert [decode_statusword(sw) for sw in (0x0250, 0x0231, 0x0233, 0x1237, 0x0217, 0x0218, 0x021F)] == [
        S.SWITCH_ON_DISABLED, S.READY_TO_SWITCH_ON, S.SWITCHED_ON, S.OPERATION_ENABLED, S.QUICK_STOP_ACTIVE,
        S.FAULT, S.FAULT_REACTION_ACTIVE]


def test_bring_up_sequence_and_shutdown() -> None:
    state = S.SWITCH_ON_DISABLED
    seen = []
    for cw in (CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION):
        state = device_transition(state, cw, 0)
        seen.append(state)
    assert seen == [S.READY_TO_SWITCH_ON, S.SWITCHED_ON, S.OPERATION_ENABLED]
    assert device_transition(S.OPERATION_ENABLED, CW_SHUTDOWN, CW_ENABLE_OPERATION) is S.READY_TO_SWITCH_ON  # 8
    assert device_transition(S.OPERATION_ENABLED, CW_SWITCH_ON, CW_ENABLE_OPERATION) is S.SWITCHED_ON        # 5
    assert device_transition(S.OPERATION_ENABLED, CW_DISABLE_VOLTAGE, 0) is S.SWITCH_ON_DISABLED             # 9
    assert device_transition(S.READY_TO_SWITCH_ON, CW_ENABLE_OPERATION, 0) is S.OPERATION_ENABLED            # 3+4
    assert device_transition(S.SWITCH_ON_DISABLED, CW_ENABLE_OPERATION, 0) is S.SWITCH_ON_DISABLED           # no skip


def test_quick_stop_and_back() -> None:
    assert device_transition(S.OPERATION_ENABLED, CW_QUICK_STOP, CW_ENABLE_OPERATION) is S.QUICK_STOP_ACTIVE  # 11
    assert device_transition(S.QUICK_STOP_ACTIVE, CW_ENABLE_OPERATION, CW_QUICK_STOP) is S.OPERATION_ENABLED  # 16
    assert device_transition(S.QUICK_STOP_ACTIVE, CW_DISABLE_VOLTAGE, CW_QUICK_STOP) is S.SWITCH_ON_DISABLED  # 12
    assert device_transition(S.SWITCHED_ON, CW_QUICK_STOP, 0) is S.SWITCH_ON_DISABLED                         # 10


def test_fault_reset_needs_a_rising_edge() -> None:
    assert device_transition(S.FAULT, CW_FAULT_RESET, 0) is S.SWITCH_ON_DISABLED                             # 15
    assert device_transition(S.FAULT, CW_FAULT_RESET, CW_FAULT_RESET) is S.FAULT                              # held bit
    assert device_transition(S.FAULT, CW_ENABLE_OPERATION, 0) is S.FAULT
    assert device_transition(S.OPERATION_ENABLED, CW_FAULT_RESET, 0) is S.OPERATION_ENABLED                   # ignored
    assert device_transition(S.FAULT_REACTION_ACTIVE, CW_FAULT_RESET, 0) is S.FAULT_REACTION_ACTIVE


@pytest.mark.parametrize("target", [S.OPERATION_ENABLED, S.READY_TO_SWITCH_ON, S.SWITCH_ON_DISABLED,
                                    S.QUICK_STOP_ACTIVE])
@pytest.mark.parametrize("start", [S.SWITCH_ON_DISABLED, S.READY_TO_SWITCH_ON, S.SWITCHED_ON, S.OPERATION_ENABLED,
                                   S.QUICK_STOP_ACTIVE, S.FAULT])
def test_master_steps_reach_every_target(start: DriveState, target: DriveState) -> None:
    """The master's controlwords, fed to the device's transitions, get there in at most four steps."""
    state, previous = start, 0
    for _ in range(4):
        cw = controlword_towards(state, target)
        if cw is None:
            break
        state, previous = device_transition(state, cw, previous), cw
    if start is S.FAULT and target is not S.OPERATION_ENABLED:
        assert state is S.FAULT                         # only recover (operation enabled) resets a fault
    elif target is S.QUICK_STOP_ACTIVE and start is not S.OPERATION_ENABLED and start is not S.QUICK_STOP_ACTIVE:
        assert state is S.SWITCH_ON_DISABLED            # quick stop of a drive without torque: power off
    else:
        assert state is target


def test_bring_up_from_fault_is_reset_then_the_standard_sequence() -> None:
    state, previous, sent = S.FAULT, 0, []
    while state is not S.OPERATION_ENABLED:
        cw = controlword_towards(state, S.OPERATION_ENABLED)
        assert cw is not None
        sent.append(cw)
        state, previous = device_transition(state, cw, previous), cw
    assert sent == [CW_FAULT_RESET, CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION]
    assert controlword_towards(S.NOT_READY_TO_SWITCH_ON, S.OPERATION_ENABLED) is None
    with pytest.raises(ValueError, match="does not steer"):
        controlword_towards(S.OPERATION_ENABLED, S.SWITCHED_ON)

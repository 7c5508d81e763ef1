"""The master's run-time state of one drive: its PDO layouts, the frames it is sent, what it last reported."""

from __future__ import annotations

from dataclasses import dataclass, field

import can
import canopen

from rdja_drivers.cia402 import DriveState
from rdja_drivers.emcy import EmcyRecord
from rdja_drivers.frame import Frame
from rdja_drivers.hardware import DriveSpec, HardwareSpec, JointEncoderSpec
from rdja_drivers.object_dictionary import wrap_int32
from rdja_drivers.pdo import PdoLayout, rpdo_cob_id

__all__ = ["HISTORY", "DriveRuntime", "drive_runtime", "extended"]

#: Decoded samples kept per drive to publish every drive's values of one SYNC together.
HISTORY = 64

#: One decoded SYNC of a drive: (SYNC index, position rad, velocity rad/s, effort N m, joint position rad,
#: joint velocity rad/s).
HistoryRow = tuple[int, float, float, float, float, float]


def extended(counts: int, last_raw: int | None, raw: int) -> int:
    """Counts of an int32 position reading extended past its roll-over: ``counts`` moved by the signed
    change from ``last_raw`` to ``raw`` (``raw`` itself for the first reading)."""
    return raw if last_raw is None else counts + wrap_int32(raw - last_raw)


@dataclass
class DriveRuntime:
    """Run-time state of one drive on the master's side."""

    spec: DriveSpec
    node: canopen.RemoteNode
    rpdo1: PdoLayout
    tpdo1: PdoLayout
    tpdo2: PdoLayout | None
    msg_rpdo1: can.Message
    msg_rpdo2: can.Message
    encoder: JointEncoderSpec | None
    i_position: int              # index of position_actual in tpdo1
    i_status1: int | None        # index of the statusword in tpdo1
    i_status2: int | None        # ... in tpdo2
    i_torque1: int | None
    i_torque2: int | None
    i_additional: int | None
    state: DriveState | None = None
    statusword: int = 0
    target: DriveState = DriveState.SWITCH_ON_DISABLED
    last_cw: int | None = None
    cw_age: int = 0
    #: A held drive told to enable: a command's set-point has gone out with a SYNC (latched), so enable
    #: operation may follow (it acts at once, and the drive then applies its latched target torque).
    armed: bool = False
    data1: bytes = b""
    data1_index: int = -1        # SYNC index the last TPDO1 sampled
    decoded_index: int = -1      # SYNC index of the last decoded sample
    rx_count: int = 0            # TPDO1s since the cycle started
    base: int = 0                # SYNC index before the cycle's first SYNC
    resyncs: int = 0
    history: list[HistoryRow | None] = field(default_factory=lambda: [None] * HISTORY)
    counts: int = 0              # unwrapped motor counts
    raw: int | None = None
    jcounts: int = 0
    jraw: int | None = None
    position: float = 0.0
    velocity: float = 0.0
    effort: float = 0.0
    jposition: float = 0.0
    jvelocity: float = 0.0
    missing: int = 0
    missing_total: int = 0
    emcy: EmcyRecord | None = None
    emcy_count: int = 0
    sent: float = 0.0            # last set-point sent (CSP, rad) or torque (CST, N m)
    hold: float = 0.0            # CSP: where to hold when the command is stale
    sent_velocity: float = 0.0   # CSP: speed of the set-points sent, rad/s (the profile's state)
    sampled: bool = False


def drive_runtime(hw: HardwareSpec, spec: DriveSpec, node: canopen.RemoteNode) -> DriveRuntime:
    """The run-time state of drive ``spec`` of ``hw`` behind the canopen node ``node``."""
    rpdo1 = PdoLayout(spec.rpdo1)
    tpdo1 = PdoLayout(spec.tpdo1)
    tpdo2 = PdoLayout(spec.tpdo2) if spec.tpdo2 else None

    def at(layout: PdoLayout | None, name: str) -> int | None:
        return layout.names.index(name) if layout is not None and name in layout.names else None

    encoder = next((e for e in hw.joint_encoders if e.drive == spec.name), None)
    return DriveRuntime(
        spec=spec, node=node, rpdo1=rpdo1, tpdo1=tpdo1, tpdo2=tpdo2,
        msg_rpdo1=Frame(arbitration_id=rpdo_cob_id(1, spec.node_id), data=bytes(rpdo1.size), is_extended_id=False),
        msg_rpdo2=Frame(arbitration_id=rpdo_cob_id(2, spec.node_id), data=bytes(2), is_extended_id=False),
        encoder=encoder, i_position=tpdo1.names.index("position_actual"),
        i_status1=at(tpdo1, "statusword"), i_status2=at(tpdo2, "statusword"),
        i_torque1=at(tpdo1, "torque_actual"), i_torque2=at(tpdo2, "torque_actual"),
        i_additional=at(tpdo1, "additional_position"))

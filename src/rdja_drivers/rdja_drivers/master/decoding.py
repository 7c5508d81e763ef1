"""TPDO decoding: the TPDOs of SYNC k paired with that SYNC, turned into SI values and one :class:`Sample`.

Each drive answers every SYNC with one TPDO1 in order, so the n-th TPDO1 of a drive since the cycle
started belongs to the n-th SYNC: a TPDO1 that comes late (after the next SYNC) still counts for the SYNC it
sampled. :meth:`Decoding._decode_drive` turns counts into actuator-side positions (gear ratio, encoder
resolution, direction), differentiates velocities over the interval between the SYNCs the samples were
taken on and scales torques (thousandths of rated torque x N); :meth:`Decoding._sample_of_sync` assembles
the newest SYNC every drive has answered, each drive's values of that very SYNC, and
:meth:`Decoding._publish` hands it to ``on_sample``.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rdja_drivers.cia402 import STATE_OF_LOW_BITS as _STATE_OF
from rdja_drivers.frame import FrameError
from rdja_drivers.master.faults import FaultStop
from rdja_drivers.master.runtime import DriveRuntime, extended
from rdja_drivers.master.sample import Floats, Sample, make_sample
from rdja_drivers.safety.supervisor import hold_text
from rdja_msgs_py.loop import DriveHold

__all__ = ["Decoding"]

_NONE = Floats()        # the joint values of a mechanism without joint encoders


class Decoding(FaultStop):
    """The receive handlers of TPDO1/TPDO2 and the decoding of one SYNC into a :class:`Sample`."""

    def _tpdo1_handler(self, d: DriveRuntime) -> Callable[[bytearray, float], None]:
        max_lag = self.MAX_LAG

        def handle(data: bytearray, timestamp: float) -> None:
            current = self._sync_index
            rx = d.rx_count = d.rx_count + 1
            j = d.base + rx
            if j > current or j < current - max_lag:   # more TPDOs than SYNCs, or SYNCs skipped
                d.base = current - rx
                d.resyncs += 1
                j = current
            d.data1 = bytes(data)
            d.data1_index = j
            if j == current:
                for x in self._drives:
                    if x.data1_index < current:
                        return
                self._tpdo_complete = True      # every drive's TPDO1 of this SYNC has come
        return handle

    def _tpdo2_handler(self, d: DriveRuntime) -> Callable[[bytearray, float], None]:
        layout = d.tpdo2
        assert layout is not None

        def handle(data: bytearray, timestamp: float) -> None:
            try:
                v = layout.unpack(data)
            except FrameError as exc:
                self.counters.malformed_frames += 1
                self.last_error = f"{d.spec.name}: {exc}"
                return
            if d.i_status2 is not None:
                self._status(d, v[d.i_status2])
            if d.i_torque2 is not None:
                d.effort = d.spec.to_torque(v[d.i_torque2])
        return handle

    def _decode(self) -> None:
        """After SYNC k: decode every drive's latest TPDO1, then publish the newest complete SYNC."""
        for d in self._drives:
            self._decode_drive(d)
        sample = self._sample_of_sync()
        if sample is not None:
            self._publish(sample)

    def _decode_drive(self, d: DriveRuntime) -> None:
        """Decode the drive's TPDO1 not decoded yet into its SI state and history (a missing one is counted
        and, after ``rpdo_timeout``, a fault stop). (Once a SYNC per drive: the spec's conversions, the
        int32 roll-over and an unchanged statusword are written out.)"""
        s = d.spec
        j = d.data1_index
        prev = d.decoded_index
        data = d.data1
        if j <= prev or not data:
            d.missing += 1
            d.missing_total += 1
            if d.missing == self._lost_cycles and d.sampled:
                self._fault_stop(f"drive {s.name} (node {s.node_id}) stopped answering: no TPDO1 for "
                                 f"{self._lost_cycles} SYNCs")
            return
        layout = d.tpdo1
        if len(data) == layout.size:
            v = layout.codec.unpack(data)
        else:
            try:
                v = layout.unpack(data)         # (raises the FrameError saying why)
            except FrameError as exc:
                self.counters.malformed_frames += 1
                self.last_error = f"{s.name}: {exc}"
                return
        d.missing = 0
        ring = self.SYNC_RING
        if not d.sampled or prev < 0 or j - prev >= ring:
            dt = 0.0
        elif self.lockstep:
            dt = (j - prev) * self.sync_period
        else:
            perf = self._sync_perf
            dt = perf[j % ring] - perf[prev % ring]
        d.decoded_index = j
        raw = v[d.i_position]
        last = d.raw
        # extended(d.counts, last, raw): the counts past the int32 roll-over
        counts = d.counts = raw if last is None else d.counts + (((raw - last + 0x80000000) & 0xFFFFFFFF) - 0x80000000)
        d.raw = raw
        pos = s.direction * (counts - s.zero_offset) * s.rad_per_count         # s.to_position(counts)
        velocity = d.velocity = (pos - d.position) / dt if dt > 0.0 else 0.0
        d.position = pos
        i = d.i_status1
        if i is not None:
            sw = v[i]
            if sw != d.statusword or _STATE_OF[sw & 0x6F] is not d.state:    # (unchanged: nothing to do)
                self._status(d, sw)
        i = d.i_torque1
        if i is not None:
            d.effort = s.direction * v[i] * s.torque_unit                     # s.to_torque
        enc = d.encoder
        if enc is not None and d.i_additional is not None:
            jraw = v[d.i_additional]
            d.jcounts = extended(d.jcounts, d.jraw, jraw)
            d.jraw = jraw
            jpos = enc.to_angle(d.jcounts)
            d.jvelocity = (jpos - d.jposition) / dt if dt > 0.0 else 0.0
            d.jposition = jpos
        d.sampled = True
        d.history[j % self.HISTORY] = (j, pos, velocity, d.effort, d.jposition, d.jvelocity)

    def _sample_of_sync(self) -> Sample | None:
        """The newest SYNC every drive has answered, each drive's values of that very SYNC, as a Sample; None
        when a drive has not answered yet, or that SYNC was published already (built without a listener too:
        the safety supervisor checks every sample)."""
        drives = self._drives
        newest = None
        for d in drives:
            if not d.sampled:
                return None
            j = d.decoded_index
            if newest is None or j < newest:
                newest = j
        if newest is None or newest <= self._published:
            return None
        self._published = newest
        k = newest % self.HISTORY
        rows = []
        for d in drives:
            e = d.history[k]
            rows.append(e if e is not None and e[0] == newest else
                        (newest, d.position, d.velocity, d.effort, d.jposition, d.jvelocity))
        # every row is of SYNC ``newest``: each drive's TPDO1 of it is fresh if it is the latest SYNC
        fresh = (newest == self._sync_index,) * len(rows)
        _, position, velocity, effort, jposition, jvelocity = zip(*rows, strict=True)
        enc = self._encoder_drives
        return make_sample(
            float(self._sync_stamp[newest % self.SYNC_RING]), Floats(position), Floats(velocity),
            Floats(effort), Floats([jposition[i] for i in enc]) if enc else _NONE,
            Floats([jvelocity[i] for i in enc]) if enc else _NONE, fresh, self._drive_hold())

    def _drive_hold(self) -> DriveHold:
        """The driver's hold state for the loop (one object while it does not change)."""
        sup = self.supervisor
        key = (self.fault, self.halted, sup.holding, sup.startup)
        if key != self._hold_key:
            fault, halted, holding, startup = key
            reason = (f"fault stop: {fault}" if fault else "halted (quick stop)" if halted
                      else hold_text(startup) if holding else "")
            self._hold = DriveHold(holding=bool(reason), reason=reason, startup=holding and startup and not fault
                                   and not halted, stop_reaction=self.safety.stop_reaction, hardware_id=self.hw.name)
            self._hold_key = key
        return self._hold

    def _publish(self, sample: Sample) -> None:
        """Hand ``sample`` to ``on_sample``, remembering its stamp to tell on-time commands from late ones."""
        ns = self._published_ns
        if ns is not None:
            before, seen = self._published_before, self._published_set
            before.append(ns)
            seen.add(ns)
            if len(before) > self.PUBLISHED_MEMORY:
                seen.discard(before.popleft())
        ns = self._published_ns = round(sample.stamp * 1e9)     # as the states' header.stamp carries it
        why = self.supervisor.on_sample(ns, sample.position, sample.velocity, sample.effort,
                                        sample.joint_position, sample.joint_velocity,
                                        self._sync_index * self.sync_period if self.lockstep else time.time())
        if why and self._want_enabled and not self.fault:
            self._fault_stop(why, reaction=self.safety.stop_reaction)     # a URDF limit, or an overload
        alarm = self.supervisor.take_alarm()      # an overload: an ERROR also under a stop latched before
        if alarm and alarm != self.fault:
            self._emit("error", alarm)
        loop = self.control_loop
        if loop is not None:                       # update: the composed loop's command answering the sample
            try:
                cmd = loop.update(sample)
                if cmd is not None:
                    self.set_command(cmd.values, cmd.stamp_ns)   # type: ignore[attr-defined]  # (Commands)
            except Exception as exc:
                self.last_error = f"the control loop failed: {type(exc).__name__}: {exc}"
        cb = self.on_sample
        if cb is not None:
            try:
                cb(sample)
            except Exception as exc:
                self.last_error = f"publishing a sample failed: {exc}"
        if loop is not None:                       # observers of the loop's results, off the command's path
            try:
                loop.observe()
            except Exception as exc:
                self.last_error = f"observing the control loop failed: {type(exc).__name__}: {exc}"

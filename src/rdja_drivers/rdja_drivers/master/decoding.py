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

from collections.abc import Callable

import numpy as np

from rdja_drivers.frame import FrameError
from rdja_drivers.master.faults import FaultStop
from rdja_drivers.master.runtime import DriveRuntime, extended
from rdja_drivers.master.sample import Sample

__all__ = ["Decoding"]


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
        and, after ``rpdo_timeout``, a fault stop)."""
        s = d.spec
        j = d.data1_index
        prev = d.decoded_index
        if j <= prev or not d.data1:
            d.missing += 1
            d.missing_total += 1
            if d.missing == self._lost_cycles and d.sampled:
                self._fault_stop(f"drive {s.name} (node {s.node_id}) stopped answering: no TPDO1 for "
                                 f"{self._lost_cycles} SYNCs")
            return
        try:
            v = d.tpdo1.unpack(d.data1)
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
        counts = d.counts = extended(d.counts, d.raw, raw)
        d.raw = raw
        pos = s.to_position(counts)
        velocity = d.velocity = (pos - d.position) / dt if dt > 0.0 else 0.0
        d.position = pos
        if d.i_status1 is not None:
            self._status(d, v[d.i_status1])
        if d.i_torque1 is not None:
            d.effort = s.to_torque(v[d.i_torque1])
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
        for d in drives:
            if not d.sampled:
                return None
        newest = min([d.decoded_index for d in drives])
        if newest <= self._published:
            return None
        self._published = newest
        k = newest % self.HISTORY
        rows = []
        for d in drives:
            e = d.history[k]
            rows.append(e if e is not None and e[0] == newest else
                        (newest, d.position, d.velocity, d.effort, d.jposition, d.jvelocity))
        enc_rows = [rows[i] for i in self._encoder_drives]
        index = self._sync_index
        _, position, velocity, effort, _, _ = zip(*rows, strict=True)
        return Sample(
            stamp=float(self._sync_stamp[newest % self.SYNC_RING]),
            position=np.array(position), velocity=np.array(velocity), effort=np.array(effort),
            joint_position=np.array([r[4] for r in enc_rows]), joint_velocity=np.array([r[5] for r in enc_rows]),
            fresh=tuple([r[0] == index for r in rows]))

    def _publish(self, sample: Sample) -> None:
        """Hand ``sample`` to ``on_sample``, remembering its stamp to tell on-time commands from late ones."""
        if self._published_ns is not None:
            before, seen = self._published_before, self._published_set
            before.append(self._published_ns)
            seen.add(self._published_ns)
            if len(before) > self.PUBLISHED_MEMORY:
                seen.discard(before.popleft())
        self._published_ns = round(sample.stamp * 1e9)     # as the states' header.stamp carries it
        why = self.supervisor.on_sample(
            self._published_ns, sample.position.tolist(), sample.velocity.tolist(), sample.effort.tolist(),
            sample.joint_position.tolist(), sample.joint_velocity.tolist(), self.now)
        if why and self._want_enabled and not self.fault:
            self._fault_stop(why, reaction=self.safety.stop_reaction)     # a URDF limit
        cb = self.on_sample
        if cb is None:
            return
        try:
            cb(sample)
        except Exception as exc:
            self.last_error = f"publishing a sample failed: {exc}"

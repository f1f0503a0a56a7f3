"""The robots' traffic: predicted states (with CRC-32), commands, poses and telemetry."""

from __future__ import annotations

import struct
import zlib

import numpy as np

from synform.messages import CommandMsg, PoseMsg, Sensed, StateMsg, Telemetry
from synform.wire.fields import (
    MAX_SPEED,
    MAX_TRAJ_ROWS,
    WireError,
    _field_choice,
    _pack,
    _unpack,
    field_bool,
    field_counters,
    field_float,
    field_int,
    field_opt_float,
    field_opt_int,
    field_str,
)


def state_crc(
    robot: str, epoch: int, seq: int, stime_s: float, period_s: float, rows: int, traj: bytes
) -> int:
    """CRC-32 (zlib) of ``robot ‖ epoch u64 ‖ seq u64 ‖ stime f64 ‖ period f64 ‖ rows u32 ‖
    traj``, little-endian: a flipped bit anywhere that matters is a counted drop, not a
    wrong leader state (msgpack alone still decodes most corrupted payloads)."""
    return zlib.crc32(
        robot.encode() + struct.pack("<QQddI", epoch, seq, stime_s, period_s, rows) + traj
    )


def encode_state(msg: StateMsg) -> bytes:
    traj = np.ascontiguousarray(msg.traj, dtype="<f8")
    raw = traj.tobytes()
    rows = traj.shape[0]
    return _pack(
        "state",
        {
            "robot": msg.sender,
            "epoch": msg.epoch,
            "seq": msg.seq,
            "stime": msg.stime_s,
            "period": msg.period_s,
            "rows": rows,
            "traj": raw,
            "crc": state_crc(msg.sender, msg.epoch, msg.seq, msg.stime_s, msg.period_s, rows, raw),
        },
    )


def decode_state(payload: bytes) -> StateMsg:
    obj = _unpack(payload, "state")
    rows = field_int(obj, "rows", 1, MAX_TRAJ_ROWS)
    raw = obj.get("traj")
    if not isinstance(raw, bytes) or len(raw) != rows * 5 * 8:
        raise WireError(f"traj: expected {rows * 5 * 8} bytes of little-endian float64")
    # Checked as Python floats: a few numpy calls cost more than the whole loop (a receiving
    # agent decodes one per period, its caches cold after sleeping).
    values = struct.unpack(f"<{rows * 5}d", raw)
    if not all(-1e9 <= v <= 1e9 for v in values):  # NaN compares false, ±inf is out
        raise WireError("traj: non-finite or out-of-range value")
    traj = np.array(values).reshape(rows, 5)
    msg = StateMsg(
        sender=field_str(obj, "robot"),
        epoch=field_int(obj, "epoch", 0, 2**63 - 1),
        seq=field_int(obj, "seq"),
        stime_s=field_float(obj, "stime"),
        period_s=field_float(obj, "period", 1e-4, 10.0),
        traj=traj,
    )
    crc = field_int(obj, "crc", 0, 2**32 - 1)
    if crc != state_crc(msg.sender, msg.epoch, msg.seq, msg.stime_s, msg.period_s, rows, raw):
        raise WireError("crc: does not match the payload (corrupted in transit)")
    return msg


MAX_NEXT_IN_S = 60.0  # a command's ``next_in``: far above any sampling period


def encode_cmd(cmd: CommandMsg) -> bytes:
    obj = {"robot": cmd.robot, "epoch": cmd.epoch, "step": cmd.step,
           "vel": cmd.v_mps, "omega": cmd.w_radps}  # fmt: skip
    if cmd.next_in_s is not None:
        obj["next_in"] = cmd.next_in_s
    return _pack("cmd", obj)


def decode_cmd(payload: bytes) -> CommandMsg:
    obj = _unpack(payload, "cmd")
    return CommandMsg(
        robot=field_str(obj, "robot"),
        epoch=field_int(obj, "epoch", 0, 2**63 - 1),
        step=field_int(obj, "step"),
        v_mps=field_float(obj, "vel", -MAX_SPEED, MAX_SPEED),
        w_radps=field_float(obj, "omega", -MAX_SPEED, MAX_SPEED),
        next_in_s=field_opt_float(obj, "next_in", 0.0, MAX_NEXT_IN_S),
    )


MAX_SENSED_ROWS = 64


def encode_pose(pose: PoseMsg) -> bytes:
    body = {"robot": pose.robot, "x": pose.x_m, "y": pose.y_m, "theta": pose.theta_rad}
    body["t"] = pose.t_s
    if pose.step is not None:
        body["step"] = pose.step
    if pose.sensed:
        body["sensed"] = [[s.x_m, s.y_m, s.radius_m, s.vx_mps, s.vy_mps] for s in pose.sensed]
    if pose.velocity is not None:
        body["vel"], body["omega"] = pose.velocity
    return _pack("pose", body)


def _sensed(obj: dict) -> tuple[Sensed, ...]:
    """The optional ``sensed`` rows ``[x, y, radius, vx, vy]`` of a pose reply."""
    rows = obj.get("sensed", [])
    if not isinstance(rows, list) or len(rows) > MAX_SENSED_ROWS:
        raise WireError(f"sensed: expected a list of at most {MAX_SENSED_ROWS} rows")
    out = []
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != 5:
            raise WireError(f"sensed.{i}: expected [x, y, radius, vx, vy]")
        cells = dict(zip(("x", "y", "radius", "vx", "vy"), row, strict=True))
        try:
            x, y = (field_float(cells, k, -1e9, 1e9) for k in ("x", "y"))
            r = field_float(cells, "radius", 0.0, 1e6)
            vx, vy = (field_float(cells, k, -MAX_SPEED, MAX_SPEED) for k in ("vx", "vy"))
        except WireError as exc:
            raise WireError(f"sensed.{i}.{exc}") from None
        out.append(Sensed(x, y, r, vx, vy))
    return tuple(out)


def _velocity(obj: dict) -> tuple[float, float] | None:
    """The optional ``vel``, ``omega`` pair of a pose reply: both numbers or both nil."""
    v = field_opt_float(obj, "vel", -MAX_SPEED, MAX_SPEED)
    w = field_opt_float(obj, "omega", -MAX_SPEED, MAX_SPEED)
    if (v is None) != (w is None):
        raise WireError("vel: vel and omega are both numbers or both nil")
    return None if v is None or w is None else (v, w)


def decode_pose(payload: bytes) -> PoseMsg:
    obj = _unpack(payload, "pose")
    return PoseMsg(
        robot=field_str(obj, "robot"),
        x_m=field_float(obj, "x", -1e9, 1e9),
        y_m=field_float(obj, "y", -1e9, 1e9),
        theta_rad=field_float(obj, "theta", -1e9, 1e9),
        t_s=field_float(obj, "t"),
        sensed=_sensed(obj),
        step=field_opt_int(obj, "step"),
        velocity=_velocity(obj),
    )


ACTIONS = ("control", "brake", "hold", "no_pose")


STATUSES = ("", "fresh", "predicted", "waiting", "stale", "hold", "stopping")


def encode_telemetry(t: Telemetry) -> bytes:
    e = t.error or (None, None, None)
    return _pack(
        "telemetry",
        {
            "robot": t.robot,
            "epoch": t.epoch,
            "step": t.step,
            "pid": t.pid,
            "t_local": t.t_local_s,
            "action": t.action,
            "status": t.status,
            "e_x": e[0],
            "e_y": e[1],
            "e_theta": e[2],
            "vel": t.command[0],
            "omega": t.command[1],
            "seq_used": t.seq_used,
            "ahead_steps": t.ahead_steps,
            "idx": t.idx,
            "syn_point": t.syn_point,
            "solve_ms": t.solve_ms,
            "jitter_ms": t.jitter_ms,
            "pose_rtt_ms": t.pose_rtt_ms,
            "tick_ms": t.tick_ms,
            "deadline_misses": t.deadline_misses,
            "skipped_ticks": t.skipped_ticks,
            "counters": t.counters,
            "cpu_s": t.cpu_s,
            "rss_mb": t.rss_mb,
        },
    )


def decode_telemetry(payload: bytes) -> Telemetry:
    obj = _unpack(payload, "telemetry")
    err = tuple(field_opt_float(obj, k) for k in ("e_x", "e_y", "e_theta"))
    if any(v is None for v in err) and any(v is not None for v in err):
        raise WireError("e_x: e_x, e_y, e_theta are all numbers or all nil")
    return Telemetry(
        robot=field_str(obj, "robot"),
        epoch=field_int(obj, "epoch", 0, 2**63 - 1),
        step=field_int(obj, "step"),
        pid=field_int(obj, "pid", 0, 2**32),
        t_local_s=field_float(obj, "t_local"),
        action=_field_choice(obj, "action", ACTIONS),
        status=_field_choice(obj, "status", STATUSES),
        error=None if err[0] is None else err,  # type: ignore[arg-type]
        command=(
            field_float(obj, "vel", -MAX_SPEED, MAX_SPEED),
            field_float(obj, "omega", -MAX_SPEED, MAX_SPEED),
        ),
        seq_used=field_opt_int(obj, "seq_used"),
        ahead_steps=field_opt_float(obj, "ahead_steps", 0.0, 1e6),
        idx=field_opt_int(obj, "idx", 0, 1_000_000),
        syn_point=field_bool(obj, "syn_point"),
        solve_ms=field_opt_float(obj, "solve_ms", 0.0, 1e6),
        jitter_ms=field_float(obj, "jitter_ms", -1e6, 1e6),
        pose_rtt_ms=field_opt_float(obj, "pose_rtt_ms", 0.0, 1e6),
        tick_ms=field_float(obj, "tick_ms", 0.0, 1e6),
        deadline_misses=field_int(obj, "deadline_misses"),
        skipped_ticks=field_int(obj, "skipped_ticks"),
        counters=field_counters(obj, "counters"),
        cpu_s=field_float(obj, "cpu_s", 0.0, 1e9),
        rss_mb=field_float(obj, "rss_mb", 0.0, 1e9),
    )

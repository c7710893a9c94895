"""A rollout on disk (`DIR/model.xml`, `DIR/assets/`, `DIR/rollout.npz`, `DIR/summary.json`) and its
independent replay.

rollout.npz: `time` (N+1, s), `qpos` (N+1 × nq) and `qvel` (N+1 × nv) in MuJoCo's layout, `ctrl`
(N × nu, N·m: the torques applied from step k to k+1) and `timestep` (s, scalar). Replay: from
`mj_resetData` of model.xml set qpos[0], qvel[0]; for each k set ctrl = ctrl[k] and call mj_step
once; the state is then qpos[k+1], qvel[k+1].
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from ..errors import SpecError
from ..files import atomic_write_text
from .model import ASSET_DIR


@dataclass(frozen=True)
class Replay:
    """Largest difference between the replayed and the recorded states over all steps."""

    steps: int
    max_qpos_error: float
    max_qvel_error: float


def write_rollout(out_dir: str | Path, rollout, summary) -> Path:
    """Write the model, its assets, the record and the summary under `out_dir` (created)."""
    out = Path(out_dir)
    (out / ASSET_DIR).mkdir(parents=True, exist_ok=True)
    for name, content in rollout.sim_model.assets.items():
        (out / ASSET_DIR / name).write_bytes(content)
    atomic_write_text(out / "model.xml", rollout.sim_model.xml)
    with open(out / "rollout.npz.tmp", "wb") as handle:
        np.savez_compressed(handle, time=rollout.time, qpos=rollout.qpos, qvel=rollout.qvel, ctrl=rollout.ctrl,
                            timestep=np.float64(rollout.timestep))
    (out / "rollout.npz.tmp").replace(out / "rollout.npz")
    atomic_write_text(out / "summary.json", json.dumps(summary.to_json_dict(), indent=1))
    return out


def read_rollout(out_dir: str | Path) -> tuple[mujoco.MjModel, dict]:
    """(model.xml loaded, the arrays of rollout.npz) of a rollout directory."""
    out = Path(out_dir)
    for name in ("model.xml", "rollout.npz"):
        if not (out / name).is_file():
            raise SpecError(out, name, "missing from the rollout directory")
    model = mujoco.MjModel.from_xml_path(str(out / "model.xml"))
    with np.load(out / "rollout.npz") as record:
        arrays = {key: record[key] for key in record.files}
    return model, arrays


def replay(model: mujoco.MjModel, record: dict) -> Replay:
    """Re-run `record`'s ctrl in `model` from its first state (module docstring) and compare."""
    if abs(float(record["timestep"]) - model.opt.timestep) > 0.0:
        raise SpecError("rollout.npz", "timestep", f"{float(record['timestep'])} s, but model.xml says {model.opt.timestep} s")
    data = mujoco.MjData(model)
    mujoco.mj_resetData(model, data)
    data.qpos[:], data.qvel[:] = record["qpos"][0], record["qvel"][0]
    worst_q = worst_v = 0.0
    for k, ctrl in enumerate(record["ctrl"]):
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data)
        worst_q = max(worst_q, float(np.abs(data.qpos - record["qpos"][k + 1]).max()))
        worst_v = max(worst_v, float(np.abs(data.qvel - record["qvel"][k + 1]).max()))
    return Replay(steps=len(record["ctrl"]), max_qpos_error=worst_q, max_qvel_error=worst_v)

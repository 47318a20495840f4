"""env.backend=warp (issue 11) on warp's CPU device: parity with the MuJoCo backend, resets of a
subset, per-world stairs boxes and markers, a diverged world, clear errors, train and resume.

Warp compiles its kernels on first use (minutes on 2 cores, then cached on disk under
~/.cache/warp), so the envs here are built once per module.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import math
import re
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

pytest.importorskip("mujoco_warp", reason="the warp extra is not installed (pip install -e '.[warp]')")

from footsteps.config import register_configs  # noqa: E402
from footsteps.envs.config import EnvConfig, TaskConfig  # noqa: E402
from footsteps.envs.footstep_env import FootstepEnv  # noqa: E402
from footsteps.geometry import quat_yaw  # noqa: E402
from footsteps.sim.backend import make_physics_batch  # noqa: E402
from footsteps.sim.model import HIDDEN_Z  # noqa: E402
from footsteps.sim.warp_batch import WARP_INSTALL, WarpPhysicsBatch  # noqa: E402
from footsteps.task.balance_assist import BalanceAssist  # noqa: E402
from footsteps.task.curriculum import StairsCurriculum  # noqa: E402
from footsteps.task.planner import PlannerConfig  # noqa: E402
from footsteps.task.targets import current_targets  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NUM_ENVS, SEED = 3, 3
# float32 physics (warp) against float64 (MuJoCo): the largest difference allowed per entry,
# relative to its scale (max |value| over the batch, at least 1). Measured: at most 3.4e-4
# (sensors_accelerometer after 1 step; 2.5e-4 for the grf reward term after 10).
PARITY_TOLERANCE = 2e-3
PARITY_STEPS = (1, 3, 10)
# Forward plans only: past the curriculum's end every plan is a staircase.
TASK = TaskConfig(planner=PlannerConfig(mode_probs={"forward": 1.0}))

register_configs()


def hold_action(env, rng) -> torch.Tensor:
    """Joint targets near each env's current joint angles, plus a little seeded noise."""
    hm = env.hm
    low, high = hm.joint_range.T
    q = env.physics.arrays.qpos[:, hm.joint_qpos_adr]
    target = (2 * q - (high + low)) / (high - low) + rng.normal(0, 0.1, q.shape)
    return torch.as_tensor(np.clip(target, -1, 1), dtype=torch.float32)


@pytest.fixture(scope="module")
def warp_env():
    env = FootstepEnv(EnvConfig(num_envs=NUM_ENVS, backend="warp"), task=TASK, seed=SEED)
    yield env
    env.close()


def test_backends_agree_after_1_3_10_steps(warp_env):
    cpu_env = FootstepEnv(EnvConfig(num_envs=NUM_ENVS), task=TASK, seed=SEED)
    warp_env.set_seed(SEED)
    tds = {"mujoco": cpu_env.reset(), "warp": warp_env.reset()}
    envs = {"mujoco": cpu_env, "warp": warp_env}
    rng = np.random.default_rng(0)
    for step in range(1, 11):
        action = hold_action(cpu_env, rng)
        for name, env in envs.items():
            td = tds[name].clone()
            td["action"] = action
            tds[name] = env.step(td)["next"]
        if step not in PARITY_STEPS:
            continue
        ours, theirs = tds["warp"], tds["mujoco"]
        for key in theirs.keys(True, True):
            a, b = ours[key].double(), theirs[key].double()
            scale = max(1.0, b.abs().max().item())
            err = (a - b).abs().max().item() / scale
            assert err <= PARITY_TOLERANCE, f"{key} after {step} steps: {err:.2e}"
    cpu_env.close()


def test_the_balance_assist_pushes_the_same_on_both_backends(warp_env):
    """task.balance_assist writes the pelvis force into each world's xfrc_applied; 3 steps with
    it agree with the MuJoCo backend, and turning it off zeroes the force."""
    assist = BalanceAssist(1000, 200, hold_frames=math.inf, end_frames=math.inf)
    task = dataclasses.replace(TASK, balance_assist=assist)
    cpu_env = FootstepEnv(EnvConfig(num_envs=NUM_ENVS), task=task, seed=SEED)
    plain = warp_env.task_cfg
    warp_env.task_cfg = task
    try:
        warp_env.set_seed(SEED)
        tds = {"mujoco": cpu_env.reset(), "warp": warp_env.reset()}
        rng = np.random.default_rng(1)
        for _ in range(3):
            action = hold_action(cpu_env, rng)
            for name, env in (("mujoco", cpu_env), ("warp", warp_env)):
                tds[name] = env.step(tds[name].clone().set("action", action))["next"]
        root = warp_env.hm.root_body
        pushed = warp_env.physics.tensors["xfrc_applied"][:, root, :3].double()
        expected = torch.as_tensor(np.stack([d.xfrc_applied[root, :3] for d in cpu_env.physics.datas]))
        assert expected.abs().max() > 1.0
        torch.testing.assert_close(pushed, expected, rtol=PARITY_TOLERANCE, atol=0.05)
        for key in ("body_height", "joints_pos", "sensors_velocimeter"):
            a, b = tds["warp"][key].double(), tds["mujoco"][key].double()
            assert (a - b).abs().max().item() / max(1.0, b.abs().max().item()) <= PARITY_TOLERANCE, key
        warp_env.task_cfg = plain
        warp_env.step(tds["warp"].clone().set("action", action))
        assert not warp_env.physics.tensors["xfrc_applied"].any()
    finally:
        warp_env.task_cfg = plain
        cpu_env.close()


def test_subset_reset_leaves_the_others_untouched(warp_env):
    td = warp_env.reset()
    rng = np.random.default_rng(1)
    for _ in range(2):
        td["action"] = hold_action(warp_env, rng)
        td = warp_env.step(td)["next"]
    t = warp_env.physics.tensors
    before = {k: t[k].clone() for k in ("qpos", "qvel", "act", "sensordata", "xpos", "mocap_pos")}
    mask = torch.tensor([False, True, False]).reshape(NUM_ENVS, 1)
    out = warp_env.reset(td.set("_reset", mask))
    for key, value in before.items():
        for i in (0, 2):
            torch.testing.assert_close(t[key][i], value[i], rtol=0, atol=0, msg=f"{key} of world {i}")
        assert not torch.equal(t[key][1], value[1]) or key == "act", f"{key} of the reset world"
    assert not t["qvel"][1].any()  # a fresh episode, at rest
    assert out["step_count"][1].item() == 0 and out["step_count"][0].item() == 2


def test_boxes_and_markers_sit_where_each_plan_says(warp_env):
    env, hm = warp_env, warp_env.hm
    cpu_env = FootstepEnv(EnvConfig(num_envs=NUM_ENVS), task=TASK, seed=SEED + 1)
    env.set_seed(SEED + 1)
    for e in (env, cpu_env):
        e.curriculum_frames = int(StairsCurriculum().end_frames) + 1  # stairs in every plan
    try:
        td, cpu_td = env.reset(), cpu_env.reset()
        ep, t = env.episode, env.physics.tensors
        pos = t["mocap_pos"].double().numpy()
        quat = t["mocap_quat"].double().numpy()
        body_of_mocap = {int(m): b for b, m in enumerate(hm.model.body_mocapid) if m >= 0}
        box_bodies = [body_of_mocap[int(m)] for m in hm.box_mocap]
        t1, t2 = current_targets(ep.footsteps, ep.index)
        for i in range(NUM_ENVS):
            box_pos, box_quat = pos[i, hm.box_mocap], quat[i, hm.box_mocap]
            # The physics placed the boxes there (body poses follow the mocap poses).
            np.testing.assert_allclose(t["xpos"][i, box_bodies].double().numpy(), box_pos, atol=1e-6)
            top = box_pos[:, 2] + hm.box_half_size[:, 2]
            visible = box_pos[:, 2] > HIDDEN_Z / 2
            steps = ep.footsteps[i].numpy()
            raised = steps[:, 2] > 1e-9
            assert raised.any() and visible.sum() == raised.sum()
            for k in np.flatnonzero(raised):
                inside = []
                for b in np.flatnonzero(visible):
                    yaw = quat_yaw(box_quat[b])
                    dx, dy = steps[k, 0] - box_pos[b, 0], steps[k, 1] - box_pos[b, 1]
                    lx = math.cos(yaw) * dx + math.sin(yaw) * dy
                    ly = -math.sin(yaw) * dx + math.cos(yaw) * dy
                    half = hm.box_half_size[b]
                    if abs(lx) <= half[0] + 1e-5 and abs(ly) <= half[1] + 1e-5:
                        inside.append(b)
                assert len(inside) == 1 and top[inside[0]] == pytest.approx(steps[k, 2], abs=1e-5)
            markers = pos[i, hm.marker_mocap]
            np.testing.assert_allclose(markers, np.stack([t1[i, :3], t2[i, :3]]), atol=1e-5)
        assert not np.allclose(pos[0, hm.box_mocap], pos[1, hm.box_mocap])  # a plan per world
        # Each walker stands on its own world's stairs, as on the CPU backend: the same contacts.
        rng = np.random.default_rng(2)
        for _ in range(3):
            action = hold_action(cpu_env, rng)
            td = env.step(td.set("action", action))["next"]
            cpu_td = cpu_env.step(cpu_td.set("action", action))["next"]
        ground_z = env.physics.contacts.ground_z
        assert np.isfinite(ground_z).all()
        np.testing.assert_allclose(ground_z, cpu_env.physics.contacts.ground_z, atol=1e-3)
        np.testing.assert_array_equal(env.physics.contacts.self_collision, cpu_env.physics.contacts.self_collision)
    finally:
        env.curriculum_frames = 0
        cpu_env.close()


def test_a_diverged_world_is_ended_counted_and_reset(warp_env):
    td = warp_env.reset()
    count = warp_env.diverged_count
    warp_env.physics.tensors["qvel"][1, :] = float("nan")
    td["action"] = torch.zeros(NUM_ENVS, warp_env.hm.num_actuators)
    out = warp_env.step(td)["next"]
    assert out["terminated"][:, 0].tolist() == [False, True, False]
    assert warp_env.diverged_count == count + 1
    assert torch.isfinite(warp_env.physics.tensors["qpos"][[0, 2]]).all()
    warp_env.reset(out.set("_reset", out["done"]))
    assert torch.isfinite(warp_env.physics.tensors["qpos"]).all()
    td = warp_env.step(out.set("action", torch.zeros(NUM_ENVS, warp_env.hm.num_actuators)))["next"]
    assert not td["terminated"][1].item()


def test_unsupported_model_features_are_named(warp_env):
    model = copy.copy(warp_env.hm.model)
    model.actuator_dyntype[0] = mujoco.mjtDyn.mjDYN_PID
    with pytest.raises(ValueError, match="mjDYN_PID.*env.backend=mujoco"):
        WarpPhysicsBatch(dataclasses.replace(warp_env.hm, model=model), 2)


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is present")
@pytest.mark.parametrize("backend", ["mujoco", "warp"])
def test_cuda_without_a_gpu_fails_with_the_install_line(warp_env, backend):
    with pytest.raises(RuntimeError, match=r"CUDA build.*" + re.escape(WARP_INSTALL)):
        make_physics_batch(warp_env.hm, EnvConfig(num_envs=2, backend=backend), "cuda")


def test_backend_warp_without_the_extra_fails_with_the_install_line(warp_env, monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco_warp", None)  # what an import sees when it is absent
    with pytest.raises(RuntimeError, match=re.escape(WARP_INSTALL)):
        make_physics_batch(warp_env.hm, EnvConfig(num_envs=2, backend="warp"), "cpu")


def read_metrics(run_dir: Path) -> list[dict]:
    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_smoke_training_on_warp_trains_and_resumes(warp_env, tmp_path):
    from footsteps.train import run_training

    def config(total):
        args = [
            "experiment=smoke",
            "env.backend=warp",
            "device=cpu",
            "logger=csv",
            "env.num_envs=2",
            "algo.frames_per_batch=32",
            "algo.minibatch_size=16",
            f"algo.total_frames={total}",
            "torch_threads=1",
        ]
        with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
            return OmegaConf.to_object(compose("config", overrides=args))

    run_training(config(32), tmp_path)
    first = read_metrics(tmp_path)
    run_training(config(64), tmp_path)  # the same run folder: resumes from its checkpoint
    rows = read_metrics(tmp_path)
    assert [float(r["step"]) for r in first] == [32]
    assert [float(r["step"]) for r in rows] == [32, 64]  # continued, not started again


def test_gpu_throughput_benchmark_runs_tiny_on_the_cpu_device(warp_env):
    import importlib.util

    spec = importlib.util.spec_from_file_location("gpu_throughput", ROOT / "benchmarks" / "gpu_throughput.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    rows = {name: value for name, value, _ in bench.main(["--tiny", "--device", "cpu"])}
    expected = {"env warp 2", "physics-only 2", "env mujoco 2 (CPU baseline)"} | {
        f"{algo} {arch} {backend} 2 envs"
        for algo in ("ppo", "sac")
        for arch in ("simple", "locomotion")
        for backend in ("warp", "mujoco")
    }
    assert set(rows) == expected
    assert all(value > 0 and math.isfinite(value) for value in rows.values())

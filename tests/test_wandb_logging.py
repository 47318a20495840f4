"""What training and evaluation send to wandb (offline), read back from the run files.

One tiny run with logger=wandb and an evaluation video at its last update (module-scoped):
the critic's explained variance, value statistics and the policy entropy per update (train/),
the video (eval/video/<mode>, where a GL backend renders), and the evaluation as a wandb run of
its own (job_type=eval) in the training run's group.
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys

import pytest
from wandb_records import history, offline_runs, run_info, wait_for_step

from footsteps.checkpoint import checkpoint_path, load_checkpoint
from footsteps.run_folder import training_video_file
from footsteps.testing import compose_train_config

FPB, UPDATES = 256, 2
TOTAL = FPB * UPDATES
SMALL = [
    "experiment=smoke",
    "env.num_envs=4",
    f"algo.frames_per_batch={FPB}",
    f"algo.total_frames={TOTAL}",
    "algo.minibatch_size=128",
    "torch_threads=1",
    "logger=wandb",
    "logger.progress_bar=false",
]
CRITIC_KEYS = (
    "train/explained_variance",
    "train/value_mean",
    "train/value_std",
    "train/value_target_mean",
    "train/value_target_std",
    "train/policy_entropy",
)


def gl_renders() -> bool:
    code = (
        'import mujoco; m = mujoco.MjModel.from_xml_string(\'<mujoco><worldbody><geom size="1"/>'
        "</worldbody></mujoco>'); r = mujoco.Renderer(m, 8, 8); r.update_scene(mujoco.MjData(m)); r.render()"
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120).returncode == 0


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from footsteps.train import run_training

    run_dir = tmp_path_factory.mktemp("wandb") / "run"
    # A video when the frame count passes TOTAL: at the last update only.
    cfg = compose_train_config([*SMALL, f"run_dir={run_dir}", f"logger.video_every={TOTAL}"])
    run_training(cfg, run_dir)
    wait_for_step(run_dir / "wandb", TOTAL)
    return run_dir


def read_metrics(run_dir):
    with open(run_dir / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_critic_fit_and_entropy_per_update(run):
    rows = read_metrics(run)
    assert len(rows) == UPDATES
    for row in rows:
        assert all(row.get(key) not in (None, "") for key in CRITIC_KEYS), row.keys()
        assert -math.inf < float(row["train/explained_variance"]) <= 1.0
        assert float(row["train/value_std"]) > 0 and float(row["train/value_target_std"]) > 0
    # The entropy is the policy's own: a diagonal Gaussian with the checkpoint's log-std.
    log_std = next(v for k, v in load_checkpoint(checkpoint_path(run))["policy"].items() if k.endswith("log_std"))
    expected = float((0.5 * math.log(2 * math.pi * math.e) + log_std).sum())
    assert float(rows[-1]["train/policy_entropy"]) == pytest.approx(expected, rel=1e-6)
    assert float(rows[0]["train/policy_entropy"]) != float(rows[-1]["train/policy_entropy"])  # it learns


def test_wandb_history_and_training_video(run):
    (record,) = offline_runs(run / "wandb")
    rows = dict(history(record))
    assert sorted(rows) == [FPB, TOTAL]
    assert all(set(CRITIC_KEYS) <= keys for keys in rows.values())
    info = run_info(record)
    assert info["job_type"] == "train" and info["group"] == run.name
    video = training_video_file(run, TOTAL)

    def has_video(keys):  # a wandb.Video is logged as eval/video/forward/{_type,path,sha256,...}
        return any(k.startswith("eval/video/forward/") for k in keys)

    if gl_renders():
        assert has_video(rows[TOTAL]) and not has_video(rows[FPB])
        import imageio.v2 as imageio

        with imageio.get_reader(video) as reader:
            frames = [frame for frame in reader]
        assert len(frames) > 1 and frames[0].std() > 0
    else:  # skipped with a warning; training is complete regardless
        assert not video.exists() and not any(has_video(keys) for keys in rows.values())


def test_evaluation_joins_the_training_runs_group(run, tmp_path):
    from footsteps.evaluation.pipeline import evaluate_run
    from footsteps.evaluation.schema import EvaluateConfig

    out = tmp_path / "eval"
    result = evaluate_run(
        EvaluateConfig(
            run=str(run), modes=["standing"], episodes=1, max_steps=5, video=False, wandb=True, out_dir=str(out)
        )
    )
    wait_for_step(out, TOTAL)
    (evaluation,) = offline_runs(out)
    (training,) = offline_runs(run / "wandb")
    info, train_info = run_info(evaluation), run_info(training)
    assert info["id"] == result["wandb"]["id"] != train_info["id"]
    assert info["job_type"] == "eval" and info["group"] == train_info["group"] == run.name
    assert [step for step, _ in history(evaluation)] == [TOTAL]


def test_video_settings():
    assert compose_train_config(["experiment=smoke"]).logger.video_every == 0
    assert compose_train_config([]).logger.video_every > 0
    from footsteps.training.training_video import TrainingVideos, crossed

    assert [crossed(b, b + 256, 512) for b in (0, 256, 512, 768)] == [False, True, False, True]
    assert not crossed(0, 10**9, 0)
    cfg = compose_train_config(["logger.video_mode=sideways"])
    with pytest.raises(ValueError, match="sideways"):
        TrainingVideos(cfg, "unused")
    cfg = compose_train_config(["logger.video_every=-1"])
    with pytest.raises(ValueError, match="video_every"):
        TrainingVideos(cfg, "unused")

"""python -m footsteps.evaluate on smoke-trained runs of every architecture.

Each arch is trained once (module fixture, about 8 s each) and evaluated with tiny episodes:
every metric present and finite, plots real PNG images, the HTML report naming them, Table 8.1
complete, modes forced, deterministic, wandb offline, videos where a GL backend exists, and
clear errors for bad input.
"""

from __future__ import annotations

import base64
import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image
from wandb_records import run_info, wait_for_step

from footsteps.evaluation.joints import TABLE_JOINTS
from footsteps.evaluation.metrics import METRICS, is_finite_metric
from footsteps.evaluation.pipeline import PLOT_FILES, evaluate_run
from footsteps.evaluation.runs import RunError
from footsteps.evaluation.schema import EvaluateConfig
from footsteps.testing import smoke_run

ROOT = Path(__file__).resolve().parents[1]
ARCHS = ("simple", "locomotion", "general")
# Two modes per arch, stairs among them (forward plans at full curriculum height).
ARCH_MODES = {
    "simple": ["forward", "lateral"],
    "locomotion": ["forward", "standing"],
    "general": ["stairs", "backward"],
}
TINY = dict(episodes=1, max_steps=30, video=False, wandb=False)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.getbasetemp() / "eval_runs"  # shared with test_compare
    return {arch: smoke_run(base / arch, arch) for arch in ARCHS}


@pytest.fixture(scope="module")
def evaluated(runs, tmp_path_factory):
    out = tmp_path_factory.mktemp("evaluated")
    results = {}
    for arch, run in runs.items():
        cfg = EvaluateConfig(run=str(run), modes=ARCH_MODES[arch], out_dir=str(out / arch), **TINY)
        results[arch] = (evaluate_run(cfg), out / arch)
    return results


def check_png(path: Path) -> None:
    assert path.is_file() and path.stat().st_size > 0, path
    with Image.open(path) as img:
        assert img.format == "PNG"
        assert img.size[0] > 0 and img.size[1] > 0
        pixels = np.asarray(img.convert("RGB"))
    assert (pixels != pixels[0, 0]).any(), f"{path} is a single colour"


@pytest.mark.parametrize("arch", ARCHS)
def test_every_metric_present_and_finite(evaluated, arch):
    result, out = evaluated[arch]
    saved = json.loads((out / "metrics.json").read_text())
    assert saved["arch"] == arch
    assert list(saved["modes"]) == ARCH_MODES[arch]
    # The thesis's 8 terms; the zero-weight ones (balance, clearance) are never computed.
    active = [name for name, weight in saved["reward_weights"].items() if weight]
    assert sorted(name for name, weight in saved["reward_weights"].items() if not weight) == ["balance", "clearance"]
    terms = [f"{kind}/{name}" for name in active for kind in ("reward_terms", "episode_reward_terms")]
    assert len(terms) == 16
    assert not any(name.endswith(("/balance", "/clearance")) for name in saved["modes"][ARCH_MODES[arch][0]])
    for mode, values in saved["modes"].items():
        for name in [*METRICS, *terms]:
            assert name in values, f"{mode}: {name} missing"
            assert is_finite_metric(name, values[name]), f"{mode}: {name} = {values[name]}"
        # touchdown_distance is undefined (null) only without touchdowns
        assert (values["touchdown_distance"] is None) == (values["touchdowns"] == 0)
        assert 0 <= values["plan_fraction"] <= 1 and 0 <= values["fall_rate"] <= 1
        assert math.isclose(values["fall_rate"] + values["truncation_rate"], 1.0)
        assert 1 <= values["episode_length"] <= 30
        assert values["episodes"] == 1
    # metrics.csv: one row per mode, the same columns
    lines = (out / "metrics.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[0] == "mode" and set(METRICS) <= set(header) and set(terms) <= set(header)
    assert [line.split(",")[0] for line in lines[1:]] == ARCH_MODES[arch]


@pytest.mark.parametrize("arch", ARCHS)
def test_table_8_1_and_gait(evaluated, arch):
    result, out = evaluated[arch]
    table = result["table_8_1"]
    assert table["mode"] == ARCH_MODES[arch][0]
    for quantity in ("torque", "speed"):
        for leg in ("Left", "Right"):
            values = table[quantity][leg]
            assert list(values) == [label for label, _ in TABLE_JOINTS]
            assert all(math.isfinite(v) and v >= 0 for v in values.values())
    # Every actuator's force is inside its force range: the torques are real N m.
    assert max(table["torque"]["Left"].values()) <= 300.0 + 1e-6
    gait = result["gait"]
    assert set(gait["sequence"]) <= {"DS", "LSS", "RSS", "flight"} and gait["sequence"]
    assert math.isclose(sum(gait["phase_fractions"].values()), 1.0)
    rows = (out / "table8_1.csv").read_text().splitlines()
    assert len(rows) == 1 + 4  # torque and speed, left and right


@pytest.mark.parametrize("arch", ARCHS)
def test_plots_are_images_and_report_references_them(evaluated, arch):
    result, out = evaluated[arch]
    html = (out / "report.html").read_text()
    assert set(result["plots"]) == set(PLOT_FILES)
    for rel in result["plots"].values():
        check_png(out / rel)
        assert f'href="{rel}"' in html, f"report does not link {rel}"
        # and embeds the very same image
        embedded = re.search(rf'src="data:image/png;base64,([^"]+)" alt="{re.escape(rel)}"', html)
        assert embedded, f"report does not embed {rel}"
        assert base64.b64decode(embedded.group(1)) == (out / rel).read_bytes()
    for heading in ("Table 8.1", "Fig 8.2", "Fig 8.3", "Fig 8.4", "Metrics per walking mode"):
        assert heading in html


def test_modes_are_forced(evaluated):
    seen = {}
    for _result, out in evaluated.values():
        for line in (out / "episodes.csv").read_text().splitlines()[1:]:
            mode, plan_mode = line.split(",")[:2]
            seen.setdefault(mode, set()).add(plan_mode)
    assert seen["forward"] == {"forward"}
    assert seen["stairs"] == {"stairs"}
    assert seen["standing"] == {"standing"}
    assert seen["backward"] == {"backward"}
    assert seen["lateral"] <= {"lateral_left", "lateral_right"}


def test_deterministic_and_default_out_dir(runs, tmp_path):
    run = shutil.copytree(runs["simple"], tmp_path / "run")
    cfg = EvaluateConfig(run=str(run), modes=["standing"], episodes=2, max_steps=10, video=False, wandb=False)
    first = evaluate_run(cfg)
    assert Path(first["out_dir"]) == run / "eval" and (run / "eval" / "report.html").is_file()
    # the same seed gives the same episodes; a checkpoint file works as run= too and finds
    # its run's config and metrics.csv
    again = evaluate_run(
        EvaluateConfig(
            **{**cfg.__dict__, "run": str(run / "checkpoints" / "checkpoint.pt"), "out_dir": str(tmp_path / "again")}
        )
    )
    assert again["modes"] == first["modes"] and again["run"] == str(run)
    assert again["table_8_1"] == first["table_8_1"]


def gl_renders() -> bool:
    """Whether MuJoCo can render here with this MUJOCO_GL, tried in a fresh process."""
    code = (
        'import mujoco; m = mujoco.MjModel.from_xml_string(\'<mujoco><worldbody><geom size="1"/>'
        "</worldbody></mujoco>'); r = mujoco.Renderer(m, 8, 8); r.update_scene(mujoco.MjData(m)); r.render()"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=120)
    return done.returncode == 0


def test_video_and_wandb(runs, tmp_path):
    run = shutil.copytree(runs["simple"], tmp_path / "run")
    (run / "wandb_run_id").write_text("evaltest01")  # as if trained with logger=wandb
    cfg = EvaluateConfig(
        run=str(run), modes=["forward"], episodes=1, max_steps=12, video=True, wandb=None, wandb_mode="offline"
    )
    cfg.render.width, cfg.render.height = 96, 72
    result = evaluate_run(cfg)
    out = run / "eval"
    if result["video_message"]:  # no GL backend here: skipped with a message, nothing else lost
        # ... but only where rendering really cannot work: where it does, a skip is a failure.
        assert not gl_renders(), f"rendering works here, yet: {result['video_message']}"
        assert "video skipped" in result["video_message"] and not result["videos"]
    else:
        video = out / result["videos"]["forward"]
        assert video.stat().st_size > 0
        import imageio.v2 as imageio

        with imageio.get_reader(video) as reader:
            frames = [frame for frame in reader]  # (list() trips on its infinite len)
        steps = int(result["modes"]["forward"]["episode_length"])
        assert len(frames) == steps + 1 and frames[0].shape == (72, 96, 3)  # reset + each step
        assert np.asarray(frames[-1]).std() > 0
        assert f'src="{result["videos"]["forward"]}"' in (out / "report.html").read_text()
    # a wandb run of its own (offline, in the output folder): job_type=eval, in the training
    # run's group (a single run's group is its own name)
    eval_id = result["wandb"]["id"]
    assert eval_id != "evaltest01" and result["wandb"]["mode"] == "offline"
    offline = list((out / "wandb").glob(f"offline-run-*-{eval_id}"))
    assert offline, list(out.iterdir())
    wait_for_step(out / "wandb", result["frames"])
    info = run_info(next(offline[0].glob("run-*.wandb")))
    assert info["job_type"] == "eval" and info["group"] == run.name and info["name"] == f"eval-{run.name}"
    media = {p.parent.name for p in (offline[0] / "files" / "media").rglob("*") if p.is_file()}
    assert {"plots", "tables"} <= media and ("videos" in media) == bool(result["videos"])


def test_no_gl_backend_gives_a_clear_message(monkeypatch):
    from footsteps.envs.render import FollowCamera, RenderOptions, RenderUnavailable

    monkeypatch.setenv("MUJOCO_GL", "disable")
    with pytest.raises(RenderUnavailable, match="MUJOCO_GL=disable"):
        FollowCamera(None, RenderOptions())


def test_bad_input_errors(runs, tmp_path):
    def evaluate(path, **kw):
        return evaluate_run(EvaluateConfig(run=str(path), **{"modes": ["forward"], **TINY, **kw}))

    with pytest.raises(RunError, match="no such file or folder"):
        evaluate(tmp_path / "nowhere")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(RunError, match=r"not a training run folder: missing config.yaml and checkpoints/checkpoint.pt"):
        evaluate(empty)
    half = shutil.copytree(runs["simple"], tmp_path / "half")
    (half / "checkpoints" / "checkpoint.pt").unlink()
    with pytest.raises(RunError, match=rf"{half} is not a training run folder: missing checkpoints/checkpoint.pt"):
        evaluate(half)

    # a config of another arch than the checkpoint
    mixed = shutil.copytree(runs["simple"], tmp_path / "mixed")
    loco = yaml.safe_load((runs["locomotion"] / "config.yaml").read_text())
    (mixed / "config.yaml").write_text(yaml.safe_dump(loco))
    with pytest.raises(RunError, match="trained with arch=simple, but .* says arch=locomotion"):
        evaluate(mixed)

    # a decoder file that is gone: the decoder resolver's error, naming the file
    moved = shutil.copytree(runs["locomotion"], tmp_path / "moved")
    config = yaml.safe_load((moved / "config.yaml").read_text())
    config["decoder"]["checkpoint"] = str(tmp_path / "gone.ckpt")
    (moved / "config.yaml").write_text(yaml.safe_dump(config))
    from footsteps.decoders import DecoderFetchError

    with pytest.raises(DecoderFetchError, match="gone.ckpt"):
        evaluate(moved)
    # ... and decoder_checkpoint= points a moved run at its decoder again
    decoder = runs["locomotion"].parent / "locomotion_decoder.ckpt"
    assert evaluate(moved, decoder_checkpoint=str(decoder), max_steps=3)["arch"] == "locomotion"

    with pytest.raises(ValueError, match="unknown mode"):
        evaluate(runs["simple"], modes=["moonwalk"])


def test_cli_reports_bad_run_clearly(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "footsteps.evaluate", f"run={tmp_path}", "episodes=1"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert f"{tmp_path} is not a training run folder" in proc.stdout + proc.stderr
    assert not (tmp_path / "outputs").exists() and not (tmp_path / ".hydra").exists()


def make_trace(T=6, terminated=True, reached=3, **kw):
    from footsteps.rollouts.rollout import EpisodeTrace

    contact = np.ones((T, 2), dtype=bool)
    contact[1:3, 1] = False  # the right foot swings at steps 1-2 and lands at step 3
    foot_xy = np.zeros((T, 2, 2))
    foot_xy[3, 1] = [1.0, 0.1]
    target_xy = np.zeros((T, 2, 2))
    target_xy[:, 0] = [0.0, 0.0]  # T1: still the footstep under the left foot
    target_xy[:, 1] = [1.0, -0.2]  # T2: where the right foot should land -> 0.3 m off
    fields = dict(
        mode="forward",
        plan_mode="forward",
        episode=0,
        env_index=0,
        length=T,
        terminated=terminated,
        truncated=not terminated,
        footsteps_reached=reached,
        plan_length=20,
        reward=np.full(T, 0.5),
        reward_terms={"step": np.full(T, 0.2)},
        joint_torque=np.zeros((T, 56)),
        joint_speed=np.zeros((T, 56)),
        foot_speed=np.zeros((T, 2)),
        foot_force=np.zeros((T, 2)),
        foot_contact=contact,
        initial_contact=np.array([True, True]),
        foot_xy=foot_xy,
        target_xy=target_xy,
        plan_xy=np.zeros((20, 2)),
        root_xy=np.zeros((T, 2)),
    )
    fields.update(kw)
    return EpisodeTrace(**fields)


def test_mode_metrics_on_constructed_episodes():
    from footsteps.evaluation.metrics import mode_metrics, touchdown_distances

    first, second = (
        make_trace(),
        make_trace(T=4, terminated=False, reached=20, reward=np.ones(4), reward_terms={"step": np.ones(4)}),
    )
    assert touchdown_distances(first) == pytest.approx([0.3])  # the nearer target, T2
    m = mode_metrics([first, second])
    assert m["episodes"] == 2 and m["touchdowns"] == 1.0
    assert m["touchdown_distance"] == pytest.approx(0.3)
    assert m["plan_fraction"] == pytest.approx((3 / 20 + 1) / 2)
    assert m["plan_completed"] == 0.5 and m["footsteps_reached"] == 11.5
    assert m["fall_rate"] == 0.5 and m["truncation_rate"] == 0.5 and m["episode_length"] == 5
    assert m["reward"] == pytest.approx((6 * 0.5 + 4 * 1.0) / 10)  # per step over all steps
    assert m["episode_reward"] == pytest.approx((3.0 + 4.0) / 2)
    assert m["reward_terms/step"] == pytest.approx((6 * 0.2 + 4) / 10)
    assert m["episode_reward_terms/step"] == pytest.approx((6 * 0.2 + 4) / 2)  # per episode, then averaged
    no_touchdown = make_trace(foot_contact=np.ones((6, 2), dtype=bool))
    assert mode_metrics([no_touchdown])["touchdown_distance"] is None


def test_mode_config_sets_every_mode_probability():
    from footsteps.config import Config
    from footsteps.rollouts.modes import mode_config
    from footsteps.task.planner import MODES

    base = Config()
    for mode in ("standing", "forward", "backward", "lateral", "curved"):
        cfg, frames = mode_config(base, mode, num_envs=3, max_steps=7)
        assert cfg.task.planner.mode_probs == {m: float(m == mode) for m in MODES}
        assert frames == 0 and cfg.env.num_envs == 3 and cfg.env.termination.max_steps == 7
    cfg, frames = mode_config(base, "stairs", num_envs=2)
    assert cfg.task.planner.mode_probs["forward"] == 1.0
    assert frames > cfg.task.stairs_curriculum.end_frames
    assert cfg.task.stairs_curriculum.height(frames) == cfg.task.stairs_curriculum.max_height
    assert cfg.env.termination.max_steps == base.env.termination.max_steps
    assert base.task.planner.mode_probs["lateral"] == 0.3  # the run's config is not changed


def test_joint_extremes_keeps_left_and_right_apart():
    """Table 8.1 on traces whose left and right legs differ: a swapped leg mapping shows."""
    from footsteps.evaluation.joints import joint_extremes
    from footsteps.sim.model import build_humanoid_model

    model = build_humanoid_model(num_step_boxes=0).model
    names = [model.actuator(i).name.split("/")[-1] for i in range(model.nu)]
    T = 5
    torque, speed = np.zeros((T, 56)), np.zeros((T, 56))
    expected = {}
    for k, (label, joint) in enumerate(TABLE_JOINTS):
        left, right = names.index("l" + joint), names.index("r" + joint)
        torque[2, left], torque[3, right] = -(10 + k), 100 + k  # |max|, either sign
        speed[1, left], speed[4, right] = 1 + k, -(20 + k)
        expected[label] = (10 + k, 100 + k, 1 + k, 20 + k)
    table = joint_extremes([make_trace(T=T, joint_torque=torque, joint_speed=speed)], names)
    for label, (tl, tr, sl, sr) in expected.items():
        assert table["torque"]["Left"][label] == tl and table["torque"]["Right"][label] == tr
        assert table["speed"]["Left"][label] == sl and table["speed"]["Right"][label] == sr

"""Figures and tables as a reader of the thesis wants them: Fig 8.2's band over seeds and its
smoothing, bar labels, the text overlay of videos, Table 8.1 beside the thesis's values, counts
as integers."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image
from tensordict import TensorDict

from footsteps.evaluation import plots, report
from footsteps.evaluation.joints import LEGS, QUANTITIES, TABLE_JOINTS
from footsteps.evaluation.learning_curves import smooth
from footsteps.evaluation.thesis_table import thesis_block


def test_band_is_the_mean_and_std_over_runs_on_shared_steps():
    a = (np.array([0.0, 10.0, 20.0, 30.0]), np.array([1.0, 2.0, 3.0, 4.0]))
    b = (np.array([0.0, 10.0, 20.0]), np.array([3.0, 4.0, 5.0]))
    steps, mean, std, n = plots.mean_band([a, b], window=1)
    assert n == 2 and list(steps) == [0.0, 10.0, 20.0]  # where both runs have data
    assert np.allclose(mean, [2.0, 3.0, 4.0]) and np.allclose(std, [1.0, 1.0, 1.0])
    steps, mean, _, _ = plots.mean_band([a, b], window=2)  # each run smoothed first
    assert np.allclose(mean, (smooth(a[1], 2)[:3] + smooth(b[1], 2)) / 2)


def curves(offset):
    steps = np.arange(1, 21) * 512.0
    return {
        "train/episode_length": (steps, 10 + offset + np.sin(steps / 2000)),
        "train/episode_reward": (steps, offset + np.cos(steps / 2000)),
    }


@pytest.mark.parametrize("grouped", [True, False])
def test_learning_curves_band_and_per_seed(tmp_path, grouped):
    runs = {"simple/seed0": curves(0), "simple/seed1": curves(2), "locomotion/seed0": curves(5)}
    if grouped:
        kwargs = dict(
            groups={"simple": ["simple/seed0", "simple/seed1"], "locomotion": ["locomotion/seed0"]},
            colors={"simple": "tab:red", "locomotion": "tab:blue"},
        )
    else:
        kwargs = dict(
            colors={k: "tab:red" for k in runs},
            styles={"simple/seed0": "-", "simple/seed1": "--", "locomotion/seed0": "-"},
        )
    path = plots.plot_learning_curves(runs, tmp_path / "fig.png", window=3, **kwargs)
    with Image.open(path) as image:
        pixels = np.asarray(image.convert("RGB"))
    # the legend sits under the panels: the bottom strip of the figure is not blank
    assert (pixels[-int(0.1 * len(pixels)) :] < 200).any()
    if grouped:  # the band is drawn: a light red fill (alpha 0.2 over white) is present
        light_red = (pixels[..., 0] > 230) & (pixels[..., 1] > 180) & (pixels[..., 1] < 225)
        assert light_red.sum() > 500


def test_phase_legend_names_each_phase_once():
    assert plots.PHASE_LEGEND == [
        "DS (double support)",
        "LSS (left single support)",
        "RSS (right single support)",
        "flight",
    ]


def test_bar_labels_show_zero_bars(tmp_path):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    plots.label_bars(ax, ax.bar([0, 1], [0.0, 0.5]), [0.0, 0.5])
    assert [t.get_text() for t in ax.texts] == ["0.00", "0.50"]
    plt.close(fig)
    path = plots.plot_mode_summary({"forward": {"plan_fraction": 0.0, "fall_rate": 1.0}}, tmp_path / "m.png")
    assert path.is_file()


def test_video_overlay_text_and_drawing():
    from footsteps.rollouts.video import draw_overlay, overlay_text
    from footsteps.task.planner import PLAN_MODES

    output = TensorDict(
        {
            "task": {"mode": torch.tensor([PLAN_MODES.index("forward"), 0]), "plan": torch.zeros(2, 12, 4)},
            "footsteps_reached": torch.tensor([[3], [0]]),
        },
        batch_size=[2],
    )
    assert overlay_text(output, 17) == "forward  step 17  footsteps 3/12"
    frame = np.full((180, 240, 3), 128, np.uint8)
    drawn = draw_overlay(frame, "forward  step 17  footsteps 3/12")
    assert drawn.shape == frame.shape and drawn.dtype == np.uint8
    changed = (drawn != frame).any(axis=-1)
    assert changed[:30, :120].any() and not changed[60:].any()  # top left only


def test_thesis_table_8_1_beside_ours():
    general = thesis_block("General")
    assert general["torque"]["Left"]["femur rx"] == 170.91 and general["speed"]["Right"]["toes rx"] == 5.52
    assert thesis_block("None")["torque"]["Right"]["tibia rx"] == 103.82
    assert thesis_block("something else") is None
    for label in ("General", "Locomotion", "None"):
        block = thesis_block(label)
        assert [q for q in block] == [q for q, _ in QUANTITIES]
        assert all(list(block[q][leg]) == [c for c, _ in TABLE_JOINTS] for q in block for leg, _ in LEGS)
    ours = {q: {leg: {c: 1.5 for c, _ in TABLE_JOINTS} for leg, _ in LEGS} for q, _ in QUANTITIES}
    spread = {q: {leg: {c: 0.25 for c, _ in TABLE_JOINTS} for leg, _ in LEGS} for q, _ in QUANTITIES}
    html = report.table81({"Locomotion": ours}, spreads={"Locomotion": spread}, runs={"Locomotion": 3})
    assert "Locomotion (ours, 3 runs)" in html and "1.50 ± 0.25" in html
    assert "Locomotion (thesis)" in html and "140.13" in html and 'class="ref"' in html


def test_counts_are_integers_in_html_tables():
    html = report.table([{"runs": 2.0, "episodes": 5.0, "frames": 1024.0, "footsteps_reached": 2.0, "reward": 0.5}])
    cells = [c.split(">")[-1] for c in html.split("</td>")[:-1]]
    assert cells == ["2", "5", "1024", "2.000", "0.500"]  # a mean keeps its decimals


def test_the_whole_plan_is_drawn_in_the_scene():
    import mujoco

    from footsteps.envs.render import PLAN_RGBA, add_plan_markers

    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom size='1 1 0.1' type='plane'/></worldbody></mujoco>"
    )
    scene = mujoco.MjvScene(model, maxgeom=20)
    mujoco.mjv_updateScene(
        model, mujoco.MjData(model), mujoco.MjvOption(), None, mujoco.MjvCamera(), mujoco.mjtCatBit.mjCAT_ALL, scene
    )
    before = scene.ngeom
    plan = np.array([[0.0, 0.1, 0.0, 0.0], [0.3, -0.1, 0.0, 0.0], [0.6, 0.1, 0.15, 0.0]])
    add_plan_markers(scene, plan, reached=1)
    assert scene.ngeom == before + 3
    added = [scene.geoms[before + k] for k in range(3)]
    assert np.allclose(added[0].rgba, PLAN_RGBA[True]) and np.allclose(added[2].rgba, PLAN_RGBA[False])
    assert np.allclose([g.pos[0] for g in added], plan[:, 0]) and added[2].pos[2] > 0.15  # on the tread
    full = mujoco.MjvScene(model, maxgeom=before + 1)
    mujoco.mjv_updateScene(
        model, mujoco.MjData(model), mujoco.MjvOption(), None, mujoco.MjvCamera(), mujoco.mjtCatBit.mjCAT_ALL, full
    )
    add_plan_markers(full, plan, reached=0)  # no room: stops at the scene's capacity
    assert full.ngeom == full.maxgeom

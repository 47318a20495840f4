"""evaluate_run: rollouts per mode -> metrics, Table 8.1, Figs 8.2-8.4, videos, report, wandb.

Outputs (default <run>/eval/): metrics.json (everything), metrics.csv (one row per mode),
episodes.csv (one row per episode), table8_1.csv, phases.csv (Fig 8.4's segments),
plots/*.png, videos/<mode>.mp4 and report.html.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from tqdm import tqdm

from footsteps import run_folder
from footsteps.evaluation import plots, report
from footsteps.evaluation.files import write_csv, write_json
from footsteps.evaluation.gait import PHASE_NAMES, phase_fractions, phase_sequence, segment_phases
from footsteps.evaluation.joints import joint_extremes, table_rows
from footsteps.evaluation.learning_curves import read_curves
from footsteps.evaluation.metrics import METRICS, episode_metrics, mode_metrics
from footsteps.evaluation.modes import check_modes
from footsteps.evaluation.report import ARCH_LABELS
from footsteps.evaluation.runs import LoadedRun, load_run
from footsteps.run_folder import EVAL_METRICS_FILE

log = logging.getLogger("footsteps.evaluate")

PLOT_FILES = {
    "fig8_2_learning_curves": "fig8_2_learning_curves.png",
    "fig8_3a_foot_speeds": "fig8_3a_foot_speeds.png",
    "fig8_3b_foot_forces": "fig8_3b_foot_forces.png",
    "fig8_4_foot_phases": "fig8_4_foot_phases.png",
    "mode_success": "mode_success.png",
    "footstep_paths": "footstep_paths.png",
}


def default_out_dir(run: LoadedRun) -> Path:
    return run_folder.eval_dir(run.run_dir)


def _analysis_trace(traces):
    """The episode shown in Figs 8.3 and 8.4: the longest (the first among equals)."""
    return max(traces, key=lambda t: (t.length, -t.episode))


def _roll_out_modes(cfg, run: LoadedRun, modes: list[str], out: Path):
    """Episodes, metrics and (optionally) a video for every mode."""
    from footsteps.evaluation.rollout import rollout_mode
    from footsteps.evaluation.video import EpisodeVideo

    traces, per_mode, videos, facts, joints = {}, {}, {}, {}, None
    video_message = None if cfg.video else "video=false"
    bar = tqdm(modes, desc="evaluate", unit="mode", dynamic_ncols=True, disable=len(modes) < 2)
    for mode in bar:
        bar.set_postfix(mode=mode)
        video = None
        if cfg.video and video_message is None:
            video = EpisodeVideo(cfg.render, run.config.env.control_timestep)
        t0 = time.perf_counter()
        traces[mode], joints, facts = rollout_mode(
            run, mode, cfg.episodes, cfg.seed, cfg.num_envs, cfg.max_steps, video=video
        )
        if video is not None:
            if video.message:
                video_message = video.message
            else:
                path = video.write(out / "videos" / f"{mode}.mp4")
                if path is not None:
                    videos[mode] = path
        per_mode[mode] = m = mode_metrics(traces[mode])
        log.info(
            "  %-8s plan %.2f  falls %.2f  length %.1f  reward %.3f  (%.1f s)",
            mode,
            m["plan_fraction"],
            m["fall_rate"],
            m["episode_length"],
            m["reward"],
            time.perf_counter() - t0,
        )
    bar.close()
    return traces, per_mode, videos, facts, joints, video_message


def evaluate_run(cfg) -> dict:
    """Evaluate the run of an EvaluateConfig; returns what metrics.json holds."""
    start = time.perf_counter()
    modes = check_modes(cfg.modes)
    if cfg.episodes < 1:
        raise ValueError(f"episodes must be >= 1 (got {cfg.episodes})")
    if cfg.max_steps is not None and cfg.max_steps < 1:
        raise ValueError(f"max_steps must be >= 1 (got {cfg.max_steps})")
    run = load_run(cfg.run, cfg.decoder_checkpoint)
    if cfg.torch_threads > 0:
        import torch

        torch.set_num_threads(cfg.torch_threads)
    run.config.device = cfg.device
    out = Path(cfg.out_dir).expanduser() if cfg.out_dir else default_out_dir(run)
    out.mkdir(parents=True, exist_ok=True)
    analysis_mode = cfg.analysis_mode if cfg.analysis_mode in modes else modes[0]
    log.info(
        "evaluating %s (arch=%s, %d frames): modes %s, %d episode(s) each -> %s",
        run.run_dir,
        run.arch,
        run.frames,
        ",".join(modes),
        cfg.episodes,
        out,
    )

    traces, per_mode, videos, facts, joints, video_message = _roll_out_modes(cfg, run, modes, out)
    if cfg.video and video_message:
        log.warning("no videos: %s", video_message)

    # Table 8.1 and Figs 8.3 / 8.4 from the analysis mode (forward walking).
    table = joint_extremes(traces[analysis_mode], joints)
    shown = _analysis_trace(traces[analysis_mode])
    contact = shown.foot_contact
    segments = segment_phases(contact[:, 0], contact[:, 1])
    gait = {
        "mode": analysis_mode,
        "episode": shown.episode,
        "length": shown.length,
        "sequence": phase_sequence(segments),
        "phase_fractions": phase_fractions(contact[:, 0], contact[:, 1]),
        "segments": len(segments),
    }

    plot_dir = out / "plots"
    label = f"{run.arch} ({run.name})"
    paths = {
        "fig8_2_learning_curves": plots.plot_learning_curves(
            {label: read_curves(run.files.metrics_csv)},
            plot_dir / PLOT_FILES["fig8_2_learning_curves"],
            title=f"Fig 8.2: training curves of {run.name} (arch={run.arch})",
        ),
        "fig8_3a_foot_speeds": plots.plot_foot_speeds(shown, plot_dir / PLOT_FILES["fig8_3a_foot_speeds"]),
        "fig8_3b_foot_forces": plots.plot_foot_forces(shown, plot_dir / PLOT_FILES["fig8_3b_foot_forces"]),
        "fig8_4_foot_phases": plots.plot_phase_timeline(shown, segments, plot_dir / PLOT_FILES["fig8_4_foot_phases"]),
        "mode_success": plots.plot_mode_summary(
            per_mode, plot_dir / PLOT_FILES["mode_success"], title=f"success per walking mode (arch={run.arch})"
        ),
        "footstep_paths": plots.plot_footstep_paths(
            {m: t[0] for m, t in traces.items()}, plot_dir / PLOT_FILES["footstep_paths"]
        ),
    }

    mode_rows = [{"mode": m, **values} for m, values in per_mode.items()]
    episode_rows = [episode_metrics(t) for m in modes for t in traces[m]]
    t81_rows = table_rows(table, ARCH_LABELS.get(run.arch, run.arch))
    phase_rows = [
        {
            "phase": s.phase,
            "name": PHASE_NAMES[s.phase],
            "start_step": s.start + 1,
            "end_step": s.end,
            "steps": s.length,
        }
        for s in segments
    ]
    write_csv(out / "metrics.csv", mode_rows)
    write_csv(out / "episodes.csv", episode_rows)
    write_csv(out / "table8_1.csv", t81_rows)
    write_csv(out / "phases.csv", phase_rows)

    result = {
        "run": str(run.run_dir),
        "checkpoint": str(run.files.checkpoint),
        "arch": run.arch,
        "train_seed": run.seed,
        "frames": run.frames,
        "settings": {
            "modes": modes,
            "episodes": cfg.episodes,
            "seed": cfg.seed,
            "num_envs": facts.get("num_envs"),
            "max_steps": facts.get("max_steps"),
            "control_timestep": facts.get("control_timestep"),
            "analysis_mode": analysis_mode,
            "plan_length": facts.get("plan_length"),
        },
        "metric_descriptions": {k: {"unit": u, "description": d} for k, (u, d) in METRICS.items()},
        "reward_weights": facts.get("reward_weights"),
        "modes": per_mode,
        "table_8_1": {"mode": analysis_mode, **table},
        "gait": gait,
        "plots": {k: p.relative_to(out).as_posix() for k, p in paths.items()},
        "videos": {k: p.relative_to(out).as_posix() for k, p in videos.items()},
        "video_message": video_message if cfg.video else None,
        "report": "report.html",
        "wandb": None,
    }
    _write_report(out, run, result, paths, videos, mode_rows, segments)

    write_json(out / EVAL_METRICS_FILE, result)
    use_wandb = run.used_wandb if cfg.wandb is None else bool(cfg.wandb)
    if use_wandb:
        from footsteps.evaluation.wandb_logging import log_evaluation

        tables = {"modes": mode_rows, "table_8_1": t81_rows, "episodes": episode_rows, "phases": phase_rows}
        try:
            result["wandb"] = log_evaluation(run, out, result, paths, tables, videos, mode=cfg.wandb_mode)
        except Exception as err:  # the evaluation itself is complete and written
            log.error("wandb logging failed (%s: %s); the local outputs are complete", type(err).__name__, err)
            result["wandb"] = {"error": f"{type(err).__name__}: {err}"}
        write_json(out / EVAL_METRICS_FILE, result)
    result["out_dir"] = str(out)
    log.info("wrote %s (%.1f s)", out / "report.html", time.perf_counter() - start)
    return result


def _write_report(
    out: Path, run: LoadedRun, result: dict, paths: dict, videos: dict, mode_rows: list[dict], segments
) -> Path:
    s = result["settings"]
    info = [
        {"key": "run", "value": str(run.run_dir)},
        {"key": "checkpoint", "value": str(run.files.checkpoint)},
        {"key": "arch", "value": run.arch},
        {"key": "training frames", "value": str(run.frames)},
        {"key": "modes", "value": ", ".join(s["modes"])},
        {"key": "episodes per mode", "value": str(s["episodes"])},
        {"key": "seed / num_envs / max_steps", "value": f"{s['seed']} / {s['num_envs']} / {s['max_steps']}"},
    ]
    metric_cols = ["mode"] + [k for k in mode_rows[0] if k != "mode"]
    gait = result["gait"]
    sequence = " &rarr; ".join(gait["sequence"][:40]) + (" ..." if len(gait["sequence"]) > 40 else "")
    fractions = ", ".join(f"{k} {v:.2f}" for k, v in gait["phase_fractions"].items())
    sections = [
        ("Run", report.table(info, ["key", "value"], left=("key", "value"))),
        (
            "Metrics per walking mode",
            '<p class="note">Deterministic policy (the Gaussian mean). plan_fraction: footsteps '
            "reached / plan length; touchdown_distance [m]: foot to the nearer of targets T1, T2 at "
            "contact onset (n/a: no touchdowns); fall_rate: terminated episodes; "
            "reward_terms/*: unweighted per-step means.</p>"
            + report.table(mode_rows, metric_cols, left=("mode",))
            + report.figure(paths["mode_success"], out, "Plan completed and fall rate per mode.")
            + report.figure(paths["footstep_paths"], out, "Top view of the first episode of each mode."),
        ),
        (
            f"Table 8.1: leg joint torques and speeds ({result['table_8_1']['mode']} walking)",
            report.table81({ARCH_LABELS.get(run.arch, run.arch): result["table_8_1"]}),
        ),
        (
            "Fig 8.2: training curves",
            report.figure(
                paths["fig8_2_learning_curves"],
                out,
                "Mean episode length (left) and mean episode reward (right) vs env steps, from metrics.csv.",
            ),
        ),
        (
            f"Fig 8.3: foot speeds and contact forces ({gait['mode']}, episode {gait['episode']}, "
            f"{gait['length']} steps)",
            report.figure(paths["fig8_3a_foot_speeds"], out, "(a) Foot speeds vs env steps.")
            + report.figure(paths["fig8_3b_foot_forces"], out, "(b) Foot contact forces vs env steps."),
        ),
        (
            "Fig 8.4: foot phases",
            f'<p>Sequence: {sequence}</p><p class="note">Fractions of steps: {report.esc(fractions)}; '
            f"{len(segments)} segments.</p>"
            + report.figure(paths["fig8_4_foot_phases"], out, "Foot phases from the feet's contact states."),
        ),
    ]
    if videos:
        sections.append(("Videos", "".join(report.video(p, out, f"{m}: first episode") for m, p in videos.items())))
    elif result.get("video_message"):
        sections.append(("Videos", f'<p class="note">{report.esc(result["video_message"])}</p>'))
    title = f"footsteps evaluation: {run.name} (arch={run.arch})"
    return report.write(out / "report.html", report.page(title, sections))

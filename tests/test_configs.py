"""Every config group composes into the typed `Config`; bad keys, types and values fail at start.

Compose with Hydra's compose API (the same config search path as `python -m footsteps.train`),
instantiate with OmegaConf.to_object, build the env of each architecture at tiny size, check
`experiment=paper` against the thesis (Table 7.1), and check the errors a user sees.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import ConfigCompositionException, MissingConfigException
from omegaconf import OmegaConf, open_dict

from footsteps.config import Config, register_configs

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"
GROUPS = ("arch", "env", "task", "reward", "algo", "collector", "logger", "experiment")
DECODER_ARCHS = ("locomotion", "general")
EMBED = {"locomotion": 7, "general": 9}  # different sizes: the latent box is read from the file
THESIS_REWARD_WEIGHTS = {  # thesis Table 5.2
    "grf": 0.15,
    "spd": 0.15,
    "step": 0.45,
    "orient": 0.05,
    "height": 0.05,
    "upper": 0.05,
    "action": 0.05,
    "torque": 0.05,
}

register_configs()


def compose_config(overrides=(), return_hydra_config=False):
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose("config", overrides=list(overrides), return_hydra_config=return_hydra_config)


def make_config(overrides=()) -> Config:
    return OmegaConf.to_object(compose_config(overrides))


def options(group: str) -> list[str]:
    """The yaml files of a group (whatever is present, including options added later)."""
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


@pytest.fixture(scope="module")
def decoder_checkpoints(tmp_path_factory):
    from footsteps.decoders.testing import write_mocapact_checkpoint

    folder = tmp_path_factory.mktemp("decoders")
    return {
        arch: write_mocapact_checkpoint(folder / f"{arch}.ckpt", embed_size=EMBED[arch], seed=i)[0]
        for i, arch in enumerate(DECODER_ARCHS)
    }


# -- every option of every group ---------------------------------------------------------------


def test_groups_are_present():
    for group in GROUPS:
        assert options(group), f"conf/{group}/ has no options"
    assert set(options("arch")) >= {"simple", "locomotion", "general"}
    assert set(options("logger")) >= {"wandb", "csv", "none"}
    assert set(options("experiment")) >= {"paper", "smoke"}
    assert set(options("algo")) >= {"ppo"}


@pytest.mark.parametrize("group,option", [(g, o) for g in GROUPS for o in options(g)], ids=lambda v: str(v))
def test_every_option_instantiates(group, option):
    cfg = make_config([f"{group}={option}"])
    assert isinstance(cfg, Config)
    # Nested nodes are the schema's dataclasses, not dicts.
    for name in ("arch", "decoder", "env", "task", "reward", "algo", "collector", "logger"):
        node = getattr(cfg, name)
        assert not isinstance(node, dict), f"cfg.{name} is a {type(node).__name__}"
    if group == "arch":
        assert cfg.arch.name == option
        assert (cfg.decoder.name is None) == (option == "simple")
    if group == "collector":
        assert cfg.collector.name == option
    if group == "logger":
        assert cfg.logger.backend == option
    if group == "experiment":
        assert cfg.experiment == option


def test_hydra_launcher_options_compose():
    from hydra.utils import get_class

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        launchers = GlobalHydra.instance().config_loader().get_group_options("hydra/launcher")
    own = sorted(p.stem for p in (CONF / "hydra" / "launcher").glob("*.yaml"))
    assert set(own) <= set(launchers)
    assert "basic" in launchers
    for launcher in launchers:
        cfg = compose_config([f"hydra/launcher={launcher}"], return_hydra_config=True)
        target = cfg.hydra.launcher._target_
        assert get_class(target), target
        # The job config itself still instantiates.
        with open_dict(cfg):
            del cfg["hydra"]
        assert isinstance(OmegaConf.to_object(cfg), Config)


# -- each architecture's env at tiny size --------------------------------------------------------


@pytest.mark.parametrize("arch", ["simple", *DECODER_ARCHS])
def test_arch_env_action_spec(arch, decoder_checkpoints):
    """Paper-sized models on a 2-env batch: the action box, and a short rollout through it."""
    from footsteps.learners.ppo.builders import make_models
    from footsteps.rollouts.env import make_env

    overrides = [f"arch={arch}", "experiment=paper", "env.num_envs=2", "env.num_threads=1"]
    if arch != "simple":
        overrides.append(f"decoder.checkpoint={decoder_checkpoints[arch]}")
    cfg = make_config(overrides)
    env = make_env(cfg, seed=0)
    try:
        spec = env.action_spec
        size = 56 if arch == "simple" else EMBED[arch]
        bound = 1.0 if arch == "simple" else 3.0
        assert tuple(spec.shape) == (2, size)
        torch.testing.assert_close(spec.space.low, torch.full((2, size), -bound))
        torch.testing.assert_close(spec.space.high, torch.full((2, size), bound))
        # Whatever the policy acts in, the simulation receives 56 joint targets in [-1, 1].
        base = env.base_env.action_spec
        assert tuple(base.shape) == (2, 56)
        assert float(base.space.low.min()) == -1.0 and float(base.space.high.max()) == 1.0

        actor, critic, _ = make_models(cfg, env)  # checks arch.action_bound against the env
        with torch.no_grad():
            rollout = env.rollout(3, actor, break_when_any_done=False)
            value = critic(rollout.select("observation").clone())
        assert rollout.get("action").shape == (2, 3, size)
        assert torch.isfinite(rollout.get(("next", "reward"))).all()
        assert value.get("state_value").shape == (2, 3, 1)
    finally:
        env.close()


# -- experiment=paper is thesis Table 7.1 --------------------------------------------------------


@pytest.mark.parametrize("overrides", [["experiment=paper"], []], ids=["paper", "default"])
@pytest.mark.parametrize("arch", ["simple", *DECODER_ARCHS])
def test_paper_is_thesis_table_7_1(arch, overrides):
    cfg = make_config([f"arch={arch}", *overrides])
    algo = cfg.algo
    assert cfg.experiment == "paper"
    assert algo.total_frames == 100_000_000
    assert algo.frames_per_batch == 57_600
    assert algo.epochs == 4
    assert algo.minibatch_size == 9_600
    assert algo.clip_epsilon == 0.2
    assert algo.target_kl == 0.3
    assert algo.max_grad_norm == 1.0
    assert algo.gae_lambda == 0.95
    assert algo.gamma == 0.99
    assert algo.entropy_coef == 0.0
    assert algo.lr == 1e-4
    assert algo.normalize_observations is True
    assert algo.normalize_rewards is True
    assert list(algo.hidden_sizes) == [1024, 1024, 1024]
    assert algo.activation == "tanh"
    assert cfg.task.stairs_curriculum.start_frames == 30e6
    assert cfg.task.stairs_curriculum.end_frames == 80e6
    assert cfg.task.stairs_curriculum.height(30e6) == 0.0
    assert math.isclose(cfg.task.stairs_curriculum.height(80e6), cfg.task.stairs_curriculum.max_height)
    assert math.isclose(cfg.task.stairs_curriculum.max_height, 0.1)
    assert cfg.env.termination.max_steps == 800
    # The thesis's terms at its weights, and our own (balance) off.
    assert {k: t.weight for k, t in cfg.reward.terms.items() if t.weight} == THESIS_REWARD_WEIGHTS
    assert cfg.reward.terms["balance"].weight == 0 and cfg.reward.terms["clearance"].weight == 0
    # The batch splits into whole env steps and whole minibatches.
    assert algo.frames_per_batch % cfg.env.num_envs == 0
    assert algo.frames_per_batch % algo.minibatch_size == 0
    if arch == "simple":
        assert cfg.arch.action_bound == 1.0
        assert cfg.decoder.name is None
    else:
        assert cfg.arch.init_std == 2.5
        assert cfg.arch.action_bound == 3.0
        assert cfg.decoder.max_latent == 3.0
        assert cfg.decoder.name == arch


def test_smoke_is_small():
    cfg = make_config(["experiment=smoke"])
    assert cfg.experiment == "smoke"
    assert cfg.algo.total_frames <= 10_000
    assert cfg.checkpoint_every == 1
    assert cfg.algo.frames_per_batch % cfg.env.num_envs == 0


def test_cli_override_reaches_the_typed_config():
    cfg = make_config(["algo.lr=3e-4", "env.num_envs=5", "+reward.terms.step.params.hit_scale=0.3"])
    assert cfg.algo.lr == 3e-4 and isinstance(cfg.algo.lr, float)
    assert cfg.env.num_envs == 5 and isinstance(cfg.env.num_envs, int)
    assert cfg.reward.terms["step"].params == {"hit_scale": 0.3}


# -- errors at compose time (Hydra's message) ----------------------------------------------------


def _message(err: BaseException) -> str:
    parts = []
    while err is not None:
        parts.append(str(err))
        err = err.__cause__ or err.__context__
    return "\n".join(parts)


def test_misspelled_key_fails_at_compose():
    with pytest.raises(ConfigCompositionException) as err:
        compose_config(["algo.lrr=1"])
    assert "algo.lrr" in _message(err.value)


@pytest.mark.parametrize(
    "override,key",
    [
        ("algo.lr=abc", "algo.lr"),
        ("env.num_envs=x", "env.num_envs"),
        ("algo.epochs=1.5", "algo.epochs"),
        ("algo.normalize_rewards=maybe", "algo.normalize_rewards"),
    ],
)
def test_wrong_type_fails_at_compose(override, key):
    with pytest.raises(ConfigCompositionException) as err:
        compose_config([override])
    message = _message(err.value)
    assert key in message
    value = override.split("=", 1)[1]
    assert f"Value '{value}'" in message  # OmegaConf's ValidationError names the bad value


def test_unknown_option_lists_the_options():
    with pytest.raises(MissingConfigException) as err:
        compose_config(["arch=simpel"])
    assert "simple" in str(err.value) and "locomotion" in str(err.value)


def test_unknown_reward_term_on_the_command_line_fails_at_compose():
    # The terms mapping is typed (name -> RewardTermConfig); a new name cannot be added from the
    # command line. Its message is OmegaConf's, naming the override.
    with pytest.raises(ConfigCompositionException) as err:
        compose_config(["+reward.terms.bogus.weight=1"])
    assert "reward.terms.bogus" in _message(err.value)


# -- invalid values: a clear message at start ----------------------------------------------------


def _run(cfg, tmp_path):
    from footsteps.train import run_training

    return run_training(cfg, tmp_path / "run")


SMALL = ["experiment=smoke", "logger=none", "env.num_envs=2", "env.num_threads=1", "torch_threads=1"]


@pytest.mark.parametrize(
    "overrides,match",
    [
        (["algo.frames_per_batch=65", "algo.minibatch_size=65"], "multiple of env.num_envs"),
        (["algo.frames_per_batch=64", "algo.minibatch_size=48"], "must divide algo.frames_per_batch"),
        (["algo.frames_per_batch=64", "algo.minibatch_size=128"], "must divide algo.frames_per_batch"),
        (
            ["algo.frames_per_batch=64", "algo.minibatch_size=32", "algo.total_frames=32"],
            "at least algo.frames_per_batch",
        ),
    ],
)
def test_invalid_batch_sizes_fail_at_start(overrides, match, tmp_path):
    cfg = make_config(SMALL + overrides)
    with pytest.raises(ValueError, match=match):
        _run(cfg, tmp_path)


@pytest.mark.parametrize(
    "override,match",
    [
        ("env.action_bounds=foo", "env.action_bounds must be one of"),
        ("env.num_envs=0", "env.num_envs must be >= 1"),
        ("task.stairs_curriculum.start_frames=9", "start_frames"),
    ],
)
def test_invalid_values_fail_when_instantiated(override, match):
    overrides = [override] + (["task.stairs_curriculum.end_frames=1"] if "curriculum" in override else [])
    with pytest.raises(ValueError, match=match):
        make_config(overrides)


def test_unknown_reward_term_in_a_config_file_fails_at_start(tmp_path):
    # What a reward/<name>.yaml with a misspelled term gives: the env names the valid terms.
    base = compose_config(SMALL)
    OmegaConf.set_struct(base, False)  # as a config file merged into the terms mapping would
    dcfg = OmegaConf.merge(base, {"reward": {"terms": {"bogus": {"weight": 1.0}}}})
    cfg = OmegaConf.to_object(dcfg)
    with pytest.raises(ValueError, match=r"unknown reward term 'bogus'.*grf"):
        _run(cfg, tmp_path)


def test_unknown_reward_param_fails_at_start(tmp_path):
    cfg = make_config(SMALL + ["+reward.terms.step.params.bogus=1"])
    with pytest.raises(ValueError, match=r"reward term 'step': unknown params"):
        _run(cfg, tmp_path)


@pytest.mark.parametrize(
    "override,match",
    [("logger.backend=foo", "logger.backend must be one of"), ("algo.activation=sigmoid", "algo.activation")],
)
def test_invalid_choices_fail_at_start(override, match, tmp_path):
    cfg = make_config(SMALL + [override])
    with pytest.raises(ValueError, match=match):
        _run(cfg, tmp_path)


def test_arch_bound_must_match_the_env(tmp_path, decoder_checkpoints):
    cfg = make_config(
        SMALL + ["arch=locomotion", f"decoder.checkpoint={decoder_checkpoints['locomotion']}", "decoder.max_latent=2.0"]
    )
    with pytest.raises(ValueError, match="arch.action_bound"):
        _run(cfg, tmp_path)


# The rules the builders check too (collectors.validate, checked_action_spec, factory.make_env,
# the SAC learner's check_settings): config_problems reports each before anything is built.
BUILDER_RULES = [
    (["collector.num_workers=2"], "collector.num_workers", "must be 1"),
    (["collector=multiprocess", "collector.num_workers=0"], "collector.num_workers=0", "integer >= 1"),
    (["collector=multiprocess", "collector.sync=false"], "collector.sync=false", "set collector.sync=true"),
    (["collector=ray", "collector.num_workers=3"], "algo.frames_per_batch", "collector.num_workers x env.num_envs"),
    (["arch.action_bound=2.0"], "arch.action_bound=2.0", "set arch.action_bound=1.0"),
    (["arch=locomotion", "decoder.max_latent=2.0"], "arch.action_bound=3.0", "decoder.max_latent=2.0"),
    (["arch=locomotion", "arch.action_offset=stand"], "arch.action_offset='stand'", "set arch.action_offset=zero"),
    (["arch=general", "arch.action_scale=0.5"], "arch.action_scale=0.5", "set arch.action_scale=1.0"),
    (["arch=locomotion", "arch.action_map=asymmetric"], "arch.action_map='asymmetric'", "outputs latents"),
    (
        ["arch=locomotion", "+reward.terms.action.params.mean_action=true"],
        "reward.terms.action.params.mean_action=true",
        "mean_action=false",
    ),
    (
        ["experiment=smoke_sac", "algo.critic_type=batchrenorm"],
        "algo.critic_type=batchrenorm",
        "needs algo.variant=crossq",
    ),
    (
        ["experiment=smoke_sac", "arch=locomotion", "algo.mirror_coef=0.5"],
        "algo.mirror_coef=0.5",
        "mirror loss needs arch=simple",
    ),
    (
        ["experiment=smoke_sac", "+reward.terms.action.params.mean_action=true"],
        "reward.terms.action.params.mean_action=true",
        "algo=sac's loc is before the tanh",
    ),
]


@pytest.mark.parametrize("overrides,key,text", BUILDER_RULES, ids=[" ".join(r[0]) for r in BUILDER_RULES])
def test_builder_rules_are_config_problems(overrides, key, text):
    from footsteps.config_checks import ConfigError, check_config, config_problems

    sac = overrides[0] == "experiment=smoke_sac"  # algo=sac's smoke sizes
    cfg = make_config(overrides if sac else ["experiment=smoke", *overrides])
    found = [p for p in config_problems(cfg) if key in p and text in p]
    assert found, config_problems(cfg)
    with pytest.raises(ConfigError) as err:
        check_config(cfg)
    assert key in str(err.value)


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["experiment=smoke"],
        ["experiment=smoke_sac"],
        ["experiment=smoke_sac", "algo.variant=crossq", "algo.critic_type=batchrenorm"],
        ["experiment=smoke", "collector=multiprocess"],
        ["experiment=smoke", "collector=ray", "collector.num_workers=4"],
        ["experiment=smoke", "arch=locomotion"],
        ["experiment=smoke", "arch=general", "decoder.max_latent=2.0", "arch.action_bound=2.0"],
        ["arch=locomotion", "reward.terms.action.weight=0", "+reward.terms.action.params.mean_action=true"],
    ],
    ids=lambda v: " ".join(v) or "default",
)
def test_default_configs_have_no_problems(overrides):
    from footsteps.config_checks import config_problems

    assert config_problems(make_config(overrides)) == []


# -- every value is written once ------------------------------------------------------------------


def _leaves(node, prefix=()):
    """(path, value) of every leaf of a plain container."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, (*prefix, key))
    else:
        yield prefix, node


def _option_values(group: str, option: str, conf: Path = CONF) -> dict[tuple, object]:
    """The leaves an option file sets, by their path in the composed config."""
    path = conf / group / f"{option}.yaml"
    package = () if "@package _global_" in path.read_text() else (group,)
    raw = OmegaConf.to_container(OmegaConf.load(path)) or {}
    raw.pop("defaults", None)
    return {(*package, *key): value for key, value in _leaves(raw)}


def _get(cfg, path):
    for key in path:
        cfg = cfg[key]
    return OmegaConf.to_container(cfg) if OmegaConf.is_config(cfg) else cfg


@pytest.mark.parametrize("group,option", [(g, o) for g in GROUPS for o in options(g)], ids=lambda v: str(v))
def test_every_option_value_arrives_under_the_default_experiment(group, option):
    """An experiment that repeated a group's values would override every other option of it."""
    cfg = compose_config([f"{group}={option}"])
    values = _option_values(group, option)
    assert values or group == "reward", f"conf/{group}/{option}.yaml sets nothing"
    for path, value in values.items():
        assert _get(cfg, path) == value, ".".join(path)


def _changed(value):
    if isinstance(value, bool):
        return not value
    if isinstance(value, (int, float)):
        return value + 1
    if isinstance(value, str):
        return value + "_changed"
    if isinstance(value, list):
        return [_changed(v) for v in value]
    if isinstance(value, dict):
        return {k: _changed(v) for k, v in value.items()}
    return value  # None stays None


@pytest.mark.parametrize("group", ["env", "task", "algo", "collector", "logger"])
def test_a_new_group_option_is_not_overridden(group, tmp_path):
    """A new option (env=big, algo=fast, ...) changing every value of its group keeps them all."""
    import shutil

    conf = tmp_path / "conf"
    shutil.copytree(CONF, conf)
    default = compose_config()
    changed = {k: _changed(v) for k, v in OmegaConf.to_container(default[group]).items()}
    (conf / group / "changed.yaml").write_text(OmegaConf.to_yaml(changed))
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose("config", overrides=[f"{group}=changed"])
    for path, value in _leaves(changed):
        assert _get(cfg[group], path) == value, f"{group}.{'.'.join(path)}"


@pytest.mark.parametrize("base", ["fast_sac", "fast_sac_forward"])
def test_crossq_is_an_algo_option_over_any_sac_experiment(base):
    """algo=crossq on a SAC experiment is its CrossQ experiment: the CrossQ settings live once, in
    conf/algo/crossq.yaml, and the experiment files only name the pair."""
    crossq = base.replace("sac", "crossq")
    over = OmegaConf.to_container(compose_config([f"experiment={base}", "algo=crossq"]))
    named = OmegaConf.to_container(compose_config([f"experiment={crossq}"]))
    assert named.pop("experiment") == crossq and over.pop("experiment") == base
    assert over == named
    algo = named["algo"]
    assert (algo["variant"], algo["critic_type"], algo["adam_beta1"], algo["policy_delay"]) == (
        "crossq",
        "batchrenorm",
        0.5,
        3,
    )
    sac = compose_config([f"experiment={base}"]).algo
    assert (sac.variant, sac.critic_type) == ("sac", "layernorm")


def test_env_side_dataclass_defaults_equal_the_group_files():
    """FootstepEnv(EnvConfig()) without Hydra is the env `python -m footsteps.train` builds."""
    from footsteps.envs.config import EnvConfig, RewardConfig, TaskConfig

    cfg = make_config()
    assert cfg.env == EnvConfig()
    assert cfg.task == TaskConfig()
    assert cfg.reward == RewardConfig()
    ours_off = dict(THESIS_REWARD_WEIGHTS, balance=0.0, clearance=0.0)
    assert {k: t.weight for k, t in RewardConfig().terms.items()} == ours_off


@pytest.mark.parametrize("group", ["algo", "arch", "collector", "logger"])
def test_group_values_have_no_second_copy_in_the_schema(group):
    """What a group file sets is MISSING in the schema: the yaml is its only copy. Each algo
    learner is typed by its own schema (ALGO_SCHEMAS: conf/algo/<name>.yaml lists <name>_schema;
    conf/algo/crossq.yaml builds on sac.yaml)."""
    from footsteps.config import structured_config

    for option in options(group):
        # an algo option is typed by the schema of the learner it names (algo=crossq: sac's)
        name = compose_config([f"algo={option}"]).algo.name if group == "algo" else None
        schema = structured_config({"algo": {"name": name}} if group == "algo" else None)
        if group == "algo":
            schema.algo.name = "???"
        for path in _option_values(group, option):
            parent = schema
            for key in path[:-1]:
                parent = parent[key]
            assert OmegaConf.is_missing(parent, path[-1]), (
                f"conf/{group}/{option}.yaml sets {'.'.join(path)}, which footsteps/config.py "
                "also defaults: make it MISSING there"
            )


def test_the_height_goal_is_one_setting():
    from footsteps.envs.config import RewardConfig

    assert not hasattr(RewardConfig(), "height_goal")
    cfg = make_config(["+reward.terms.height.params.goal=1.05"])
    assert cfg.reward.terms["height"].params == {"goal": 1.05}


def test_configs_saved_with_the_old_height_goal_still_load():
    from footsteps.config import upgrade_saved_config
    from footsteps.evaluation.runs import config_from_dict

    saved = OmegaConf.to_container(OmegaConf.structured(make_config()))
    saved["reward"]["height_goal"] = None  # what runs saved before the height goal was one setting
    assert (
        upgrade_saved_config(saved)["reward"] == OmegaConf.to_container(OmegaConf.structured(make_config()))["reward"]
    )
    assert "height_goal" in saved["reward"]  # the saved dict itself is left as it was
    saved["reward"]["height_goal"] = 1.07
    cfg = config_from_dict(saved, "old run")
    assert cfg.reward.terms["height"].params == {"goal": 1.07}


def test_configs_saved_with_the_old_names_still_load_and_resume():
    """task.curriculum (now task.stairs_curriculum) and collector.backend direct / process (now
    single / multiprocess): an old run's config reads as today's, so evaluate and resume accept it."""
    from footsteps.config import upgrade_saved_config
    from footsteps.evaluation.runs import config_from_dict
    from footsteps.training.resume_check import check_resume_config, with_current_defaults

    today = OmegaConf.to_container(OmegaConf.structured(make_config()))
    saved = copy.deepcopy(today)
    saved["task"]["curriculum"] = saved["task"].pop("stairs_curriculum")
    saved["collector"]["backend"] = "direct"
    assert upgrade_saved_config(saved) == today
    check_resume_config(with_current_defaults(upgrade_saved_config(saved)), today, "old checkpoint")
    cfg = config_from_dict(saved, "old run")
    assert cfg.collector.backend == "single" and cfg.task.stairs_curriculum.max_height == 0.1
    saved["collector"]["backend"] = "process"
    assert upgrade_saved_config(saved)["collector"]["backend"] == "multiprocess"

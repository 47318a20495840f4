"""End-to-end PPO training throughput: frames/s of collection plus update, ours vs a tutorial build.

Measured in one run, in one process, with the same network and update sizes on both sides:

  ours      the real training loop (footsteps.training.loop.Trainer.train, what `python -m
            footsteps.train` runs, unchanged) at `experiment=paper` sizes with fewer frames: 64
            batched envs, actor and critic MLP 3 x 1024 tanh, 4 epochs, clip 0.2, GAE 0.95 / 0.99,
            lr 1e-4, grad-norm clip 1.0, observation and reward normalization; for arch=simple (56
            joint targets) and arch=locomotion (a generated decoder checkpoint at the real sizes:
            embed 20, hidden 1024 x 3 with LayerNorm and ELU, in MoCapAct's exact file format). The
            KL early stop is off (algo.target_kl=null) so that every update does all its epochs,
            as the baseline does.
  baseline  the same update written the way TorchRL's PPO tutorial writes it, on dm_control's
            composer env: composer.Environment with the CMUHumanoidPositionControlledV2020 walker
            on a floor, the same 13 walker observables, 0.005 / 0.03 s timesteps, a minimal task
            that terminates when the root falls below 0.6 m (each reset recompiles the MJCF,
            composer's default), started from our env's standing pose; wrapped by TorchRL's
            DMControlWrapper (which refuses a composer env: its type check admits only
            dm_control.rl.control.Environment, so a one-line subclass relaxes it); DoubleToFloat +
            CatTensors + ObservationNorm (init_stats) + StepCounter; a TanhNormal actor with
            NormalParamExtractor and a ValueOperator, both MLP 3 x 1024 tanh; a Collector over 1
            env (with --parallel also a ParallelEnv of 2); per epoch GAE over the batch, a
            ReplayBuffer with SamplerWithoutReplacement, ClipPPOLoss, grad-norm clip 1.0, Adam.

Sizes: frames_per_batch 4,800 (75 steps of 64 envs), minibatch 4,800, 4 epochs (quick: 1,920 /
1,920 / 4). Thesis Table 7.1 has 57,600 frames per update in minibatches of 9,600, too slow to
time here; with 4 epochs every frame goes through 4 minibatch passes in both, so the update cost
per frame is the paper's. The contenders take turns, one update each per round (--rounds), in
threads of which only one runs at a time, so that load from other processes, which drifts over
minutes, hits all of them alike. frames/s = frames / (collection + update time).

    python benchmarks/train_throughput.py             # ~3-5 min on a 2-core machine
    python benchmarks/train_throughput.py --quick     # ~1 min: 1,920 frames per update, 1 round
    python benchmarks/train_throughput.py --parallel  # also the ParallelEnv(2) baseline

Compare rows of one run, not across runs: the load average is printed at the start and end.

--algo sac: SAC gradient steps/s and frames/s of footsteps.learners.sac (make_learner over
make_env, conf/algo/sac.yaml's defaults, arch=simple unless --archs says otherwise) driven by a
torchrl Collector (the trainer's path for SAC is being written), and, in the same run after each
of its updates, a plain-PyTorch SAC gradient step of the same sizes (benchmarks/sac_floor.py: no
TensorDict, vmap or loss module): the floor. It prints ours / floor per round and their median
(target >= 0.8). Warm-up is off (algo.warmup_frames=0), so each round is one collected batch and
utd_ratio * frames_per_batch gradient steps; torch runs --torch-threads threads (default 1).

    python benchmarks/train_throughput.py --algo sac            # ~1-2 min on a 2-core machine
    python benchmarks/train_throughput.py --algo sac --quick    # ~30 s
    python benchmarks/train_throughput.py --algo sac --sac-overrides algo.batch_size=512
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

warnings.filterwarnings("ignore", message=".*DISPLAY.*")  # glfw, imported by dm_control
warnings.filterwarnings("ignore", category=DeprecationWarning)
warnings.filterwarnings("ignore", category=FutureWarning)

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from composer_baseline import composer_worker, make_composer_torchrl, standing_state  # noqa: E402

CORES = os.cpu_count() or 1


class Result:
    def __init__(self, name: str):
        self.name = name
        self.frames = 0
        self.collect_s: list[float] = []
        self.update_s: list[float] = []
        self.episodes = 0
        self.build_s = 0.0
        self.note = ""

    def add(self, frames: int, collect: float, update: float, episodes: int) -> None:
        self.frames += frames
        self.collect_s.append(collect)
        self.update_s.append(update)
        self.episodes += episodes

    @property
    def fps(self) -> float:
        return self.frames / (sum(self.collect_s) + sum(self.update_s))

    @property
    def collect_fps(self) -> float:
        return self.frames / sum(self.collect_s)


# -- taking turns ---------------------------------------------------------------------------------


class RoundRobin:
    """Contenders take turns, one update each: only one of them runs at any time.

    Each runs its own loop in a thread and hands over after every update, so that load from
    other processes on the machine, which drifts over minutes, hits every contender alike.
    """

    def __init__(self, names):
        self.names = list(names)
        self.active = set(self.names)
        self.turn = self.names[0]
        self.cond = threading.Condition()

    def wait(self, name: str) -> None:
        with self.cond:
            self.cond.wait_for(lambda: self.turn == name)

    def _advance(self, name: str) -> None:
        i = self.names.index(name)
        following = self.names[i + 1 :] + self.names[: i + 1]
        self.turn = next((n for n in following if n in self.active), None)
        self.cond.notify_all()

    def handover(self, name: str) -> None:
        with self.cond:
            self._advance(name)
        self.wait(name)

    def finish(self, name: str) -> None:
        with self.cond:
            self.active.discard(name)
            if self.turn == name:
                self._advance(name)


class NoStop:  # Trainer.train's stop flag (StopRequest needs the main thread for its signals)
    def __bool__(self):
        return False


# -- ours: the real Trainer ---------------------------------------------------------------------


def make_decoder_checkpoint(folder: Path) -> Path:
    from footsteps.decoders.testing import write_mocapact_checkpoint

    path, _ = write_mocapact_checkpoint(folder / "locomotion_like.ckpt", embed_size=20, hidden_sizes=(1024, 1024, 1024))
    return path


def ours_config(arch: str, args, decoder: Path | None):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from footsteps.config import register_configs

    register_configs()
    overrides = [
        f"arch={arch}",
        "experiment=paper",
        "logger=none",
        "logger.progress_bar=false",
        f"algo.frames_per_batch={args.frames_per_batch}",
        f"algo.minibatch_size={args.minibatch}",
        f"algo.epochs={args.epochs}",
        f"algo.total_frames={args.frames_per_batch * args.rounds}",
        "algo.target_kl=null",
        f"algo.hidden_sizes=[{','.join([str(args.hidden)] * 3)}]",
        f"env.num_envs={args.num_envs}",
        "checkpoint_every=1000000",
        "resume=false",
    ]
    if decoder is not None:
        overrides.append(f"decoder.checkpoint={decoder}")
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return OmegaConf.to_object(compose("config", overrides=overrides))


class Ours:
    """footsteps.training.loop.Trainer.train, unchanged; its logger hands over after each update."""

    def __init__(self, name: str, cfg, run_dir: Path):
        from footsteps.training.loop import Trainer

        self.name, self.cfg = name, cfg
        self.result = Result(name)
        start = time.perf_counter()
        self.trainer = Trainer(cfg, run_dir)
        self.result.build_s = time.perf_counter() - start
        self.result.note = f"{cfg.env.num_envs} envs"

    def run(self, turns: RoundRobin) -> None:
        log = self.trainer.logger.log

        def log_and_hand_over(metrics, step, **kwargs):  # kwargs: the training videos
            log(metrics, step, **kwargs)
            self.result.add(
                self.cfg.algo.frames_per_batch,
                metrics["time/collect_s"],
                metrics["time/update_s"],
                int(metrics.get("train/episodes", 0)),
            )
            turns.handover(self.name)  # the Trainer starts its next collection clock after this

        self.trainer.logger.log = log_and_hand_over
        turns.wait(self.name)
        try:
            self.trainer.train(NoStop())
        finally:
            self.trainer.close()


# -- baseline: the TorchRL tutorial's PPO on dm_control's composer env --------------------------


def dmcontrol_wrapper_accepts_composer(state: dict) -> str:
    from dm_control import composer  # noqa: F401
    from torchrl.envs import DMControlWrapper

    wrapped = make_composer_torchrl(state)
    try:
        DMControlWrapper(env=wrapped._env)
        return "accepted"
    except TypeError as err:
        return f"refused ({str(err)[:70]}...)"
    finally:
        wrapped.close()


def tutorial_env(base, obs_init_steps: int):
    from torchrl.envs import CatTensors, Compose, DoubleToFloat, ObservationNorm, StepCounter, TransformedEnv

    keys = [k for k in base.observation_spec.keys() if isinstance(k, str)]
    env = TransformedEnv(
        base,
        Compose(
            DoubleToFloat(),
            CatTensors(in_keys=keys, out_key="observation", del_keys=True),
            ObservationNorm(in_keys=["observation"]),
            StepCounter(),
        ),
    )
    batched = len(env.batch_size)  # 0 for one env, 1 for a ParallelEnv: [workers, time, obs]
    env.transform[2].init_stats(num_iter=obs_init_steps, reduce_dim=(0, 1) if batched else 0, cat_dim=batched)
    return env


def tutorial_modules(env, hidden: list[int]):
    import torch
    from tensordict.nn import NormalParamExtractor, TensorDictModule
    from torch import nn
    from torchrl.modules import MLP, ProbabilisticActor, TanhNormal, ValueOperator

    obs = env.observation_spec["observation"].shape[-1]
    act = env.action_spec.shape[-1]
    low = env.action_spec.space.low.reshape(-1, act)[0]  # one env's box (ParallelEnv: batched spec)
    high = env.action_spec.space.high.reshape(-1, act)[0]
    actor_net = nn.Sequential(
        MLP(in_features=obs, out_features=2 * act, num_cells=hidden, activation_class=nn.Tanh), NormalParamExtractor()
    )
    policy = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=["observation"], out_keys=["loc", "scale"]),
        spec=env.action_spec,
        in_keys=["loc", "scale"],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": low, "high": high},
        return_log_prob=True,
    )
    value = ValueOperator(
        MLP(in_features=obs, out_features=1, num_cells=hidden, activation_class=nn.Tanh), in_keys=["observation"]
    )
    with torch.no_grad():  # as the tutorial does, to initialize (and check) both modules
        td = env.reset()
        policy(td)
        value(td)
    return policy, value


class Baseline:
    """The TorchRL PPO tutorial's loop (collector, per-epoch GAE, replay buffer, ClipPPOLoss)."""

    def __init__(self, name: str, args, state: dict, parallel: int = 0):
        import torch
        from torchrl.collectors import Collector
        from torchrl.data import LazyTensorStorage, ReplayBuffer
        from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
        from torchrl.envs import ParallelEnv
        from torchrl.objectives import ClipPPOLoss
        from torchrl.objectives.value import GAE

        self.name, self.args = name, args
        self.result = Result(name)
        start = time.perf_counter()
        threads = torch.get_num_threads()
        if parallel:
            # num_threads: keep this process's torch threads (ParallelEnv would lower them), so
            # its update runs on as many threads as the others'.
            base = ParallelEnv(
                parallel,
                composer_worker,
                create_env_kwargs={"state": state},
                mp_start_method="spawn",
                num_threads=threads,
            )
        else:
            base = make_composer_torchrl(state)
        self.env = tutorial_env(base, args.obs_init_steps)
        torch.set_num_threads(threads)
        self.policy, value = tutorial_modules(self.env, [args.hidden] * 3)
        fpb = args.frames_per_batch
        self.collector = Collector(
            self.env, self.policy, frames_per_batch=fpb, total_frames=fpb * args.rounds, split_trajs=False
        )
        self.buffer = ReplayBuffer(storage=LazyTensorStorage(max_size=fpb), sampler=SamplerWithoutReplacement())
        self.advantage = GAE(gamma=0.99, lmbda=0.95, value_network=value, average_gae=True)
        self.loss = ClipPPOLoss(
            actor_network=self.policy,
            critic_network=value,
            clip_epsilon=0.2,
            entropy_bonus=False,
            entropy_coeff=0.0,
            critic_coeff=1.0,
            loss_critic_type="smooth_l1",
        )
        self.optim = torch.optim.Adam(self.loss.parameters(), 1e-4)
        self.result.build_s = time.perf_counter() - start
        self.result.note = f"ParallelEnv({parallel})" if parallel else "1 env"

    def run(self, turns: RoundRobin) -> None:
        import torch

        args, fpb = self.args, self.args.frames_per_batch
        turns.wait(self.name)
        collect_start = time.perf_counter()
        try:
            for data in self.collector:
                collect = time.perf_counter() - collect_start
                update_start = time.perf_counter()
                for _ in range(args.epochs):
                    self.advantage(data)
                    self.buffer.extend(data.reshape(-1).cpu())
                    for _ in range(fpb // args.minibatch):
                        sub = self.buffer.sample(args.minibatch)
                        out = self.loss(sub)
                        loss = out["loss_objective"] + out["loss_critic"]
                        if "loss_entropy" in out.keys():
                            loss = loss + out["loss_entropy"]
                        loss.backward()
                        torch.nn.utils.clip_grad_norm_(self.loss.parameters(), 1.0)
                        self.optim.step()
                        self.optim.zero_grad()
                self.collector.update_policy_weights_()
                update = time.perf_counter() - update_start
                self.result.add(data.numel(), collect, update, int(data.get(("next", "done")).sum()))
                turns.handover(self.name)
                collect_start = time.perf_counter()
        finally:
            self.collector.shutdown()
            if not self.env.is_closed:
                self.env.close()


def run_in_turns(contenders) -> None:
    turns = RoundRobin([c.name for c in contenders])
    errors = []

    def target(c):
        try:
            c.run(turns)
        except BaseException as err:  # noqa: BLE001 - re-raised in the main thread
            errors.append(err)
        finally:
            turns.finish(c.name)

    threads = [threading.Thread(target=target, args=(c,), name=c.name) for c in contenders]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        raise errors[0]


# -- --algo sac: our SAC update beside a plain-PyTorch SAC step ---------------------------------


def sac_config(arch: str, args, decoder: Path | None):
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from footsteps.config import register_configs

    register_configs()
    overrides = [
        f"arch={arch}",
        "algo=sac",
        "experiment=paper",
        "logger=none",
        f"env.num_envs={args.num_envs}",
        f"algo.frames_per_batch={args.frames_per_batch}",
        "algo.warmup_frames=0",
        f"torch_threads={args.torch_threads}",
        *args.sac_overrides,
    ]
    if decoder is not None:
        overrides.append(f"decoder.checkpoint={decoder}")
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return OmegaConf.to_object(compose("config", overrides=overrides))


def run_sac(args) -> None:
    import statistics

    import torch
    from sac_floor import PlainSAC, random_batch
    from torchrl.collectors import Collector

    from footsteps.learners import make_learner
    from footsteps.rollouts.env import make_env

    torch.set_num_threads(args.torch_threads)
    with tempfile.TemporaryDirectory(prefix="train_throughput_sac_") as tmp:
        decoder = make_decoder_checkpoint(Path(tmp)) if any(a != "simple" for a in args.archs) else None
        for arch in args.archs:
            cfg = sac_config(arch, args, decoder if arch != "simple" else None)
            algo = cfg.algo
            env = make_env(cfg)
            learner = make_learner(cfg, env)
            obs = env.observation_spec["observation"].shape[-1]
            act = env.action_spec.shape[-1]
            floor = PlainSAC(
                obs,
                act,
                algo.hidden_sizes,
                algo.critic_hidden_sizes,
                algo.num_critics,
                layernorm=algo.critic_type == "layernorm",
            )
            floor_batch = random_batch(algo.batch_size, obs, act)
            for _ in range(3):
                floor.step(floor_batch)
            collector = Collector(
                env,
                learner.policy,
                frames_per_batch=algo.frames_per_batch,
                total_frames=algo.frames_per_batch * (args.rounds + 1),
            )
            print(
                f"\nSAC arch={arch}: variant {algo.variant}, critic {algo.critic_type} {algo.num_critics} x "
                f"{algo.critic_hidden_sizes}, actor {algo.hidden_sizes}, batch {algo.batch_size}, utd "
                f"{algo.utd_ratio}, {cfg.env.num_envs} envs, {algo.frames_per_batch} frames per batch, "
                f"fused_adam {algo.fused_adam}, compile {algo.compile}, critic_vmap {algo.critic_vmap}, "
                f"{torch.get_num_threads()} torch thread(s); obs {obs}, action {act}"
            )
            rows, frames, collect_s, update_s = [], 0, 0.0, 0.0
            start = time.perf_counter()
            try:
                for i, batch in enumerate(collector):
                    collect = time.perf_counter() - start
                    t = time.perf_counter()
                    metrics = learner.update(batch, False)
                    collector.update_policy_weights_()
                    update = time.perf_counter() - t
                    n_floor = max(10, min(100, int(algo.utd_ratio * algo.frames_per_batch)))
                    t = time.perf_counter()
                    for _ in range(n_floor):
                        floor.step(floor_batch)
                    floor_rate = n_floor / (time.perf_counter() - t)
                    if i > 0:  # the first round warms up (and compiles, with algo.compile)
                        ours = metrics["time/updates_per_s"]
                        rows.append((ours, floor_rate))
                        frames += batch.numel()
                        collect_s += collect
                        update_s += update
                        print(
                            f"  round {i}: {ours:6.1f} gradient steps/s, floor {floor_rate:6.1f}, "
                            f"ours / floor {ours / floor_rate:.2f}; collect {collect:.1f} s, update {update:.1f} s",
                            flush=True,
                        )
                    start = time.perf_counter()
            finally:
                collector.shutdown()
                env.close()
            ratios = [o / f for o, f in rows]
            print(
                f"  arch={arch}: {statistics.median(o for o, _ in rows):.1f} gradient steps/s (median of rounds), "
                f"floor {statistics.median(f for _, f in rows):.1f}; ours / floor median "
                f"{statistics.median(ratios):.2f} (rounds {', '.join(f'{r:.2f}' for r in ratios)})  target >= 0.8: "
                f"{'met' if statistics.median(ratios) >= 0.8 else 'NOT met'}"
            )
            print(
                f"  frames/s end to end {frames / (collect_s + update_s):.0f} (collect {frames / collect_s:.0f} f/s, "
                f"update {frames / update_s:.0f} f/s at utd {algo.utd_ratio})"
            )


# -------------------------------------------------------------------------------------------------


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="~1 min: frames_per_batch 1,920, 1 round")
    p.add_argument("--frames-per-batch", type=int, default=None, help="default 4800 (quick 1920)")
    p.add_argument("--minibatch", type=int, default=None, help="default = frames per batch")
    p.add_argument("--epochs", type=int, default=4)
    p.add_argument("--num-envs", type=int, default=64, help="our batched envs (experiment=paper: 64)")
    p.add_argument(
        "--rounds", type=int, default=None, help="updates per contender, taken in turns (default 2, quick 1)"
    )
    p.add_argument("--hidden", type=int, default=1024, help="MLP width (3 layers)")
    p.add_argument(
        "--obs-init-steps",
        type=int,
        default=None,
        help="baseline ObservationNorm.init_stats steps (default 200, quick 50), not timed",
    )
    p.add_argument("--archs", nargs="+", default=["simple", "locomotion"])
    p.add_argument(
        "--parallel", action="store_true", help="also the baseline on TorchRL's ParallelEnv of 2 composer envs"
    )
    p.add_argument(
        "--algo",
        choices=["ppo", "sac"],
        default="ppo",
        help="sac: SAC gradient steps/s beside the plain-PyTorch floor (see above)",
    )
    p.add_argument(
        "--sac-overrides", nargs="*", default=[], help="--algo sac: Hydra overrides, e.g. algo.batch_size=512"
    )
    p.add_argument("--torch-threads", type=int, default=1, help="--algo sac: torch threads (default 1)")
    args = p.parse_args(argv)
    if args.algo == "sac":
        args.frames_per_batch = args.frames_per_batch or (256 if args.quick else 1024)
        args.rounds = args.rounds or (2 if args.quick else 4)
        if args.num_envs == p.get_default("num_envs"):
            args.num_envs = 16
        if args.archs == p.get_default("archs"):
            args.archs = ["simple"]
        load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(f"train throughput --algo sac: {CORES} cores; load average at start {load0:.2f}")
        t0 = time.perf_counter()
        run_sac(args)
        load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
        print(f"\nload average at the end {load1:.2f}; total wall time {time.perf_counter() - t0:.0f} s")
        return
    args.frames_per_batch = args.frames_per_batch or (1920 if args.quick else 4800)
    args.minibatch = args.minibatch or args.frames_per_batch
    args.rounds = args.rounds or (1 if args.quick else 2)
    args.obs_init_steps = args.obs_init_steps or (50 if args.quick else 200)
    if args.frames_per_batch % args.num_envs or args.frames_per_batch % args.minibatch:
        p.error("--frames-per-batch must be a multiple of --num-envs and of --minibatch")

    t0 = time.perf_counter()
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    import mujoco
    import torch
    import torchrl

    print(
        f"train throughput: {CORES} cores, torch {torch.__version__} ({torch.get_num_threads()} threads), "
        f"torchrl {torchrl.__version__}, mujoco {mujoco.__version__}; load average at start {load0:.2f}"
    )
    print(
        f"sizes (both sides): frames_per_batch {args.frames_per_batch:,}, minibatch {args.minibatch:,}, "
        f"{args.epochs} epochs, actor and critic MLP 3 x {args.hidden} tanh; ours {args.num_envs} envs, "
        f"KL early stop off; {args.rounds} round(s), one update per contender per round"
    )

    contenders = []
    with tempfile.TemporaryDirectory(prefix="train_throughput_") as tmp:
        tmp = Path(tmp)
        decoder = make_decoder_checkpoint(tmp) if any(a != "simple" for a in args.archs) else None
        _, state = standing_state()
        print(
            f"DMControlWrapper(env=composer.Environment): {dmcontrol_wrapper_accepts_composer(state)}; "
            "the baseline relaxes that check in a one-line subclass"
        )
        baseline = Baseline("tutorial PPO, composer", args, state)
        # Order within a round: ours simple, baseline, ours locomotion, [ParallelEnv baseline].
        for i, arch in enumerate(args.archs):
            cfg = ours_config(arch, args, decoder if arch != "simple" else None)
            contenders.append(Ours(f"ours arch={arch}", cfg, tmp / arch))
            if i == 0:
                contenders.append(baseline)
        if baseline not in contenders:
            contenders.append(baseline)
        if args.parallel:
            contenders.append(Baseline("tutorial PPO, composer ", args, state, parallel=2))
        print(f"built in {time.perf_counter() - t0:.0f} s; timing ...", flush=True)
        run_in_turns(contenders)

    results = [c.result for c in contenders]
    print()
    header = (
        f"{'contender':<26} {'envs':<14} {'frames':>7} {'collect s':>9} {'update s':>9} "
        f"{'frames/s':>9} {'collect f/s':>11} {'update f/s':>10} {'ep.len':>6}"
    )
    print(header)
    print("-" * len(header))
    for r in results:
        ep_len = f"{r.frames / r.episodes:6.1f}" if r.episodes else f"{'-':>6}"
        print(
            f"{r.name:<26} {r.note:<14} {r.frames:7d} {sum(r.collect_s):9.1f} {sum(r.update_s):9.1f} "
            f"{r.fps:9.0f} {r.collect_fps:11.0f} {r.frames / sum(r.update_s):10.0f} {ep_len}"
        )
    print(
        "frames/s = frames / (collection + update), end to end over all rounds; collect f/s and update f/s\n"
        "are the two parts alone; ep.len = frames per ended episode (each fall resets the env)"
    )

    base = next(r for r in results if r.note == "1 env")
    par = [r for r in results if r.note.startswith("ParallelEnv")]
    print()
    for r in results:
        if not r.name.startswith("ours"):
            continue
        # The same frames per update on both sides: the ratio of a round is the ratio of times.
        per_round = [
            (cb + ub) / (co + uo) for co, uo, cb, ub in zip(r.collect_s, r.update_s, base.collect_s, base.update_s)
        ]
        ratio = r.fps / base.fps
        line = (
            f"{r.name} / tutorial 1 env: {ratio:5.2f}x (rounds: {', '.join(f'{x:.2f}' for x in per_round)})"
            f"  target >= 4: {'met' if ratio >= 4 else 'NOT met'}"
        )
        if par:
            line += f";  / tutorial ParallelEnv(2): {r.fps / par[0].fps:5.2f}x"
        print(line)
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(
        f"\nload average at the end {load1:.2f} (1 min; this benchmark adds up to {CORES}); "
        f"total wall time {time.perf_counter() - t0:.0f} s"
    )


if __name__ == "__main__":
    main()

"""Physics-only control steps/s of the CPU backend's substeps: a Python thread pool (what
PhysicsBatch runs: chunks of MjData, mj_step(model, data, substeps) per env; MuJoCo releases
the GIL) against mujoco.rollout's native thread pool (issue 11), same model, same envs.

Contenders, each on 1 and on --threads threads, measured in interleaved rounds so that load on
the machine hits them alike (median and all rounds printed):

  pool                 PhysicsBatch's scheme: ctrl written, mj_step x substeps, per env;
  rollout              mujoco.rollout over all envs (persistent pool, skip_checks): the state,
                       ctrl, mocap poses and warmstart of each env gathered into arrays, the
                       substeps rolled out, nothing written back (a lower bound on its cost);
  rollout + setState   the same, plus each env's final physics state written back into its
                       MjData (what an env would need before its forward pass; the forward pass
                       itself, which the env needs for observations and contacts, is not timed).

    python benchmarks/substep_threads.py [--num-envs 64] [--threads 2] [--seconds 3] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from composer_baseline import standing_state  # noqa: E402  (puts the repository on sys.path)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args(argv)

    import mujoco
    from mujoco import rollout

    hm, start = standing_state()
    model, n, substeps = hm.model, args.num_envs, hm.control_substeps
    ctrl = np.clip(start["act"][None] + 0.05 * np.random.default_rng(0).standard_normal((n, model.nu)), -1, 1)

    def fresh_datas():
        datas = [mujoco.MjData(model) for _ in range(n)]
        for d in datas:
            d.qpos[:], d.act[:], d.ctrl[:] = start["qpos"], start["act"], start["act"]
            d.mocap_pos[:], d.mocap_quat[:] = start["mocap_pos"], start["mocap_quat"]
            mujoco.mj_forward(model, d)
        return datas

    state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    ctrl_spec = mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_MOCAP_POS | mujoco.mjtState.mjSTATE_MOCAP_QUAT
    state0 = np.zeros((n, mujoco.mj_stateSize(model, state_spec)))
    controls = np.zeros((n, substeps, mujoco.mj_stateSize(model, ctrl_spec)))
    models = [model] * n  # skip_checks: one model per rollout, inputs at their full shapes
    warmstart = np.zeros((n, model.nv))
    out_state = np.zeros((n, substeps, state0.shape[1]))
    out_sensors = np.zeros((n, substeps, model.nsensordata))

    def pool_contender(threads):
        datas = fresh_datas()
        bounds = np.linspace(0, n, threads + 1).astype(int)
        chunks = [range(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
        pool = ThreadPoolExecutor(threads) if threads > 1 else None

        def chunk(c):
            for i in c:
                datas[i].ctrl[:] = ctrl[i]
                mujoco.mj_step(model, datas[i], substeps)

        def step():
            if pool is None:
                chunk(chunks[0])
            else:
                for f in [pool.submit(chunk, c) for c in chunks]:
                    f.result()

        return step

    def rollout_contender(threads, write_back):
        datas, scratch = fresh_datas(), [mujoco.MjData(model) for _ in range(threads)]

        def step():
            for i, d in enumerate(datas):
                d.ctrl[:] = ctrl[i]
                mujoco.mj_getState(model, d, state0[i], state_spec)
                mujoco.mj_getState(model, d, controls[i, 0], ctrl_spec)
                warmstart[i] = d.qacc_warmstart
            controls[:, 1:] = controls[:, :1]
            rollout.rollout(
                models,
                scratch,
                state0,
                controls,
                control_spec=ctrl_spec,
                nstep=substeps,
                initial_warmstart=warmstart,
                state=out_state,
                sensordata=out_sensors,
                persistent_pool=True,
                skip_checks=True,
            )
            if write_back:
                for i, d in enumerate(datas):
                    mujoco.mj_setState(model, d, out_state[i, -1], state_spec)

        return step

    contenders = {}
    for threads in sorted({1, args.threads}):
        contenders[f"pool {threads} thread(s)"] = pool_contender(threads)
        contenders[f"rollout {threads} thread(s)"] = rollout_contender(threads, False)
        contenders[f"rollout + setState {threads} thread(s)"] = rollout_contender(threads, True)

    def rate(step) -> float:
        step()
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < args.seconds:
            step()
            steps += 1
        return steps * n / (time.perf_counter() - t0)

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    results = {name: [] for name in contenders}
    for _ in range(args.rounds):
        for name, step in contenders.items():
            results[name].append(rate(step))
    rollout.shutdown_persistent_pool()
    print(
        f"physics-only, {n} envs x {substeps} substeps per control step, {args.rounds} interleaved "
        f"rounds x {args.seconds:g} s; load average {load:.2f} at start, "
        f"{os.getloadavg()[0]:.2f} at the end (1 min)"
    )
    for name, rates in results.items():
        print(
            f"{name:<34} {statistics.median(rates):9,.0f} control steps/s  "
            f"(rounds: {', '.join(f'{r:,.0f}' for r in rates)})"
        )
    one = {kind: statistics.median(results[f"{kind} 1 thread(s)"]) for kind in ("pool", "rollout")}
    if args.threads > 1:
        for kind in ("pool", "rollout"):
            many = statistics.median(results[f"{kind} {args.threads} thread(s)"])
            print(f"{kind}: {args.threads} threads / 1 thread = {many / one[kind]:.2f}")


if __name__ == "__main__":
    main()

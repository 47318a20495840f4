"""One footstep env stepped on command, for paired runs of two checkouts (env_throughput.py
--baseline). Run with PYTHONPATH set to the checkout whose `footsteps` is measured; it touches
nothing else of the benchmarks, so a checkout without this file can be the baseline.

Protocol (stdin / stdout, one line each): it prints "ready <footsteps/__init__.py it imported>"
once built and warmed up; each line
"<seconds>" runs random actions through step_and_maybe_reset for that long and prints
"<control steps> <elapsed s> <episodes ended> <CPU s of this process>"; an empty line ends it.

    python benchmarks/env_worker.py NUM_ENVS THREADS [SEED]
"""

import sys
import time


def main(argv: list[str]) -> None:
    num_envs, threads = int(argv[0]), int(argv[1])
    seed = int(argv[2]) if len(argv) > 2 else 0
    from footsteps.envs.config import EnvConfig
    from footsteps.envs.factory import make_env

    env = make_env(EnvConfig(num_envs=num_envs, num_threads=threads), seed=seed)
    td = env.reset()

    def step() -> int:
        nonlocal td
        td.set("action", env.action_spec.rand())
        out, td = env.step_and_maybe_reset(td)
        return int(out.get(("next", "done")).sum())

    for _ in range(10):
        step()
    import footsteps

    print("ready", footsteps.__file__, flush=True)
    for line in sys.stdin:
        if not line.strip():
            break
        seconds, steps, episodes = float(line), 0, 0
        cpu = time.process_time()
        start = time.perf_counter()
        while True:
            episodes += step()
            steps += 1
            elapsed = time.perf_counter() - start
            if elapsed >= seconds:
                break
        print(steps * num_envs, elapsed, episodes, time.process_time() - cpu, flush=True)
    env.close()


if __name__ == "__main__":
    main(sys.argv[1:])

# Several worker processes on this machine, each stepping its own batched env of env.num_envs
# simulations (TorchRL Collector(backend="process") -> MultiSyncCollector). algo.frames_per_batch
# is split evenly across the workers and must be a multiple of num_workers x env.num_envs.
# MuJoCo threads per worker: (env.num_threads, or this process's cores when 0) // num_workers.
name: multiprocess
backend: multiprocess
num_workers: 2

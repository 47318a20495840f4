# Ray actors as collection workers, on this machine or across a Ray cluster (TorchRL
# Collector(backend="ray") -> RayCollector). Needs `pip install -e '.[ray]'`.
# collector.ray_address: null (the schema's default) starts a local Ray instance; "auto" joins
# the cluster started with `ray start --head` on this node (see launchers/README.md). Each actor asks Ray for the
# CPUs it steps with: (env.num_threads, or this process's cores when 0) // num_workers.
name: ray
backend: ray
num_workers: 2

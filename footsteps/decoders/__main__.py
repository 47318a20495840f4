"""``footsteps-decoders fetch|info`` (or ``python -m footsteps.decoders``): install or inspect MoCapAct decoders."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .checkpoint import DecoderCheckpoint, DecoderCheckpointError, load_decoder_checkpoint, normalization_std
from .fetch import DecoderFetchError, default_cache_dir, fetch_decoders


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return args.command(args)
    except (DecoderFetchError, DecoderCheckpointError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 1


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=_program_name(), description=__doc__)
    commands = parser.add_subparsers(required=True, metavar="{fetch,info}")
    fetch = commands.add_parser("fetch", help="download MoCapAct's multi-clip policies into the cache")
    fetch.add_argument(
        "--cache-dir", type=Path, default=None, help=f"default: $FOOTSTEPS_CACHE or {default_cache_dir()}"
    )
    fetch.add_argument("--force", action="store_true", help="download again even if the files are cached")
    fetch.add_argument(
        "--hub-cache",
        type=Path,
        default=None,
        help="Hugging Face cache for the downloaded archive (default: $HF_HUB_CACHE)",
    )
    fetch.add_argument("--endpoint", default=None, help=argparse.SUPPRESS)  # a Hub endpoint ($HF_ENDPOINT)
    fetch.set_defaults(command=_fetch)
    info = commands.add_parser("info", help="describe a decoder checkpoint")
    info.add_argument("path", type=Path)
    info.set_defaults(command=_info)
    return parser


def _program_name() -> str:
    """`footsteps-decoders` when run as the console script, else the `python -m` form."""
    return (
        "footsteps-decoders"
        if Path(sys.argv[0]).name.startswith("footsteps-decoders")
        else "python -m footsteps.decoders"
    )


def _fetch(args: argparse.Namespace) -> int:
    paths = fetch_decoders(args.cache_dir, force=args.force, endpoint=args.endpoint, hub_cache=args.hub_cache)
    for name, path in paths.items():
        print(f"{name}: {path}")
    return 0


def _info(args: argparse.Namespace) -> int:
    print(describe(load_decoder_checkpoint(args.path)))
    return 0


def describe(checkpoint: DecoderCheckpoint) -> str:
    """Human-readable summary: sizes, layers, normalization statistics per key."""
    norm = " + LayerNorm" if checkpoint.layer_norm else ""
    layers = " -> ".join(
        str(size) for size in (checkpoint.input_size, *checkpoint.hidden_sizes, checkpoint.action_size)
    )
    lines = [
        f"checkpoint:  {checkpoint.path}",
        f"embed size:  {checkpoint.embed_size}",
        f"layers:      {layers} (Linear{norm} + {checkpoint.activation} per hidden layer"
        f"{', tanh output' if checkpoint.squash_output else ''})",
        f"input:       {checkpoint.proprio_size} proprioceptive values + {checkpoint.embed_size} latent",
        "normalization ((x - mean) / sqrt(var + 1e-8)):",
    ]
    for key, size in zip(checkpoint.obs_keys, checkpoint.obs_sizes):
        mean, std = checkpoint.obs_mean[key], normalization_std(checkpoint.obs_var[key])
        lines.append(
            f"  {key:<28} {size:>3}  mean [{mean.min():+.3g}, {mean.max():+.3g}]  "
            f"std [{std.min():.3g}, {std.max():.3g}]"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())

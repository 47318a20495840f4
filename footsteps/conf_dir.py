"""Where the Hydra configs live: the copy shipped in an installed wheel, or a checkout's conf/.

The top-level conf/ is the one source of the configs; setup.py ships it inside the wheel as
footsteps/conf. A source checkout or an editable install has no footsteps/conf, so it reads
conf/ itself. Users add config dirs of their own with `hydra.searchpath=[file:///their/conf]`.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def conf_dir() -> Path:
    """The config directory that the entry points hand to Hydra (an absolute path)."""
    shipped = PACKAGE_DIR / "conf"
    return shipped if shipped.is_dir() else PACKAGE_DIR.parent / "conf"

"""Where the example data live.

The example data (the Grand Challenge subject DM, two healthy subjects, the OpenSim generic
models) are never copied into this repository. They are found, at call time (never at import
time), in the folder named by the environment variable ``KNEETRIBO_DATA``.
"""

from __future__ import annotations

import os
from pathlib import Path

from kneetribo.errors import InputError

DATA_ENV_VAR = "KNEETRIBO_DATA"


def data_root() -> Path:
    """Root folder of the example data, from ``$KNEETRIBO_DATA``.

    Raises
    ------
    InputError
        If the variable is unset or does not name an existing folder.
    """
    value = os.environ.get(DATA_ENV_VAR)
    if not value:
        raise InputError(
            f"the example data folder is unknown: set {DATA_ENV_VAR} to the folder that holds "
            "'grand-challenge-dm/', 'knee-healthy/' and 'opensim-models/'"
        )
    root = Path(value).expanduser().resolve()
    if not root.is_dir():
        raise InputError(f"{DATA_ENV_VAR}={value!r} is not an existing folder")
    return root


def example_file(relative_path: str) -> Path:
    """Path of one example data file, e.g. ``"grand-challenge-dm/implant/tibial_insert.stl"``."""
    path = data_root() / relative_path
    if not path.exists():
        raise InputError(f"example data file {path} does not exist (under ${DATA_ENV_VAR})")
    return path

"""Checkpoints of a transient run: the stepper's full state, saved atomically as ``.npz``.

:meth:`kneetribo.solvers.ehl.transient.TransientStepper.checkpoint` makes a
:class:`StepperCheckpoint` and :meth:`~kneetribo.solvers.ehl.transient.TransientStepper.restart`
continues from one, bitwise as an uninterrupted run (docs/solver.md, "Transient stepper").
"""

from __future__ import annotations

import dataclasses
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kneetribo.physics.greenwood_tripp import AsperityParameters
from kneetribo.solvers.ehl.contact import LineContact


def contact_to_dict(contact: LineContact) -> dict:
    """The contact as a JSON-able dict (its asperity parameters as a nested dict)."""
    out = dataclasses.asdict(contact)
    out["asperity"] = None if contact.asperity is None else dataclasses.asdict(contact.asperity)
    return out


def contact_from_dict(values: dict) -> LineContact:
    """The contact of :func:`contact_to_dict`'s dict."""
    values = dict(values)
    if values.get("asperity") is not None:
        values["asperity"] = AsperityParameters(**values["asperity"])
    return LineContact(**values)


@dataclass(frozen=True)
class StepperCheckpoint:
    """The full state of a :class:`~kneetribo.solvers.ehl.transient.TransientStepper`.

    ``config`` holds the contact, the settings, the step-size controller and the counters
    (JSON-able; floats round-trip exactly through ``repr``), ``arrays`` the inputs, the
    accepted times and states and the LU factors of the chord iteration (with JFO's Schur
    complement the Jacobian they were made from, factored again on restart).
    """

    config: dict
    arrays: dict

    def save(self, path) -> Path:
        """Write an ``.npz`` atomically (a temporary file in the same folder, then rename)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as handle:
                np.savez(handle, _config=np.array(json.dumps(self.config)), **self.arrays)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path) -> StepperCheckpoint:
        """Read a checkpoint that :meth:`save` wrote."""
        with np.load(Path(path), allow_pickle=False) as data:
            config = json.loads(str(data["_config"]))
            arrays = {k: data[k].copy() for k in data.files if k != "_config"}
        return cls(config, arrays)

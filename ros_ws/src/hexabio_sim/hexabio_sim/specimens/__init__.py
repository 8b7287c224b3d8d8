"""Specimen models behind the simulated rig, and the loader of specimen files.

A file's ``model`` picks the model: ``linear`` (``base.LinearSpecimen``), ``spine_fsu``
(``spine.SpineSpecimen``), ``wrist`` (``wrist.WristSpecimen``), ``tibia_construct``
(``tibia.TibiaConstructSpecimen``), ``knee`` (``knee.KneeSpecimen``). ``base`` holds what
every model shares; no model imports this package's loader.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from hexabio_core.schema import read_yaml
from hexabio_sim.specimens.base import (
    LinearSpecimen,
    LinearSpecimenSpec,
    Specimen,
    SpecimenError,
    validate_spec,
)
from hexabio_sim.specimens.knee import knee_from_spec_dict
from hexabio_sim.specimens.spine import spine_from_spec_dict
from hexabio_sim.specimens.tibia import tibia_from_spec_dict
from hexabio_sim.specimens.wrist import wrist_from_spec_dict

# model: -> the function that builds it from (rig, the parsed document, its source)
MODELS = {
    'spine_fsu': spine_from_spec_dict,
    'wrist': wrist_from_spec_dict,
    'tibia_construct': tibia_from_spec_dict,
    'knee': knee_from_spec_dict,
}


def specimen_from_dict(rig, data: Any, source: str = '<dict>') -> Specimen:
    """Build the specimen a parsed specimen document describes, for ``rig``.

    Parameters
    ----------
    rig : hexabio_kinematics.rig.Rig
        The rig the specimen is mounted on (its home pose and COR place the specimen).
    data : dict
        The parsed document; ``model`` picks the model (``linear`` when absent).
    source : str
        Where it came from, for the error message.

    Returns
    -------
    Specimen
        The model ``model`` names, placed at the rig's home pose and COR.

    Raises
    ------
    SpecimenError
        The document is malformed; the message names the file and the field.
    """
    if not isinstance(data, dict):
        raise SpecimenError(f'invalid specimen file {source}: top level must be a mapping')
    build = MODELS.get(data.get('model'))
    if build is not None:
        return build(rig, data, source)
    spec = validate_spec(LinearSpecimenSpec, data, source)
    return LinearSpecimen(spec.stiffness.array(), spec.damping.array(), spec.preload_wrench,
                          rig.T_home @ rig.T_platform_cor, name=spec.name)


def default_specimen_path() -> Path:
    """The shipped default specimen: a linear lumbar FSU."""
    return Path(str(resources.files('hexabio_sim') / 'config' / 'specimen_linear_default.yaml'))


def load_specimen(rig, path: str | Path | None = None) -> Specimen:
    """Load a specimen file (default: the shipped linear lumbar FSU) for ``rig``.

    Parameters
    ----------
    rig : hexabio_kinematics.rig.Rig
        The rig the specimen is mounted on.
    path : str or Path or None, optional
        The specimen file; None: default_specimen_path().

    Returns
    -------
    Specimen
        specimen_from_dict's.

    Raises
    ------
    SpecimenError
        The file cannot be read or is malformed; the message names the file and the field.
    """
    path = default_specimen_path() if path is None else Path(path)
    return specimen_from_dict(rig, read_yaml(path, SpecimenError, 'specimen file'), str(path))

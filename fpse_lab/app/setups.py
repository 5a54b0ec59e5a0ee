"""Setups for the application: ``load_setup(path)`` and the text a run file stores for a setup."""

from __future__ import annotations

import os
from pathlib import Path

import yaml

from .. import setupfile
from ..errors import UserError
from ..setupfile import (  # noqa: F401  (what the command line takes from setups: the sweep's grammar and defaults)
    SWEEP_RATE_C_PER_MIN, SWEEP_SETTLE_FOR_S, SWEEP_SETTLE_WITHIN_C, SWEEP_TIMEOUT_S, Setup, parse_temperatures,
)


def load_setup(path: str | os.PathLike) -> Setup:
    """Read and validate a setup file.

    The file's text is kept with the setup, so a run recorded from it stores the file verbatim.

    Parameters
    ----------
    path : str or path-like
        A setup file (YAML; ``fpse-lab schema`` prints its JSON schema).

    Returns
    -------
    Setup
        The validated setup (``fpse_lab.setupfile.Setup``, a frozen pydantic model).

    Raises
    ------
    UserError
        The file is missing or unreadable, is not valid YAML, or a key or value is wrong; the
        message names the file, the key and the value.

    Examples
    --------
    >>> import fpse_lab as fl
    >>> setup = fl.load_setup("configs/config2.yaml")
    >>> setup.name, setup.sensor.sample_rate_hz
    ('config2', 1000.0)
    """
    setup, text = setupfile.load_setup(Path(path))
    setup._source_text, setup._source_path = text, str(path)
    return setup


def setup_text(setup: Setup) -> tuple[str, str]:
    """The setup text and source a run file stores: the file verbatim, if ``setup`` is still what it says.

    A setup built in Python, or changed since it was loaded (``model_copy(update=...)``), is
    stored as YAML of its fields, with a first line saying so.
    """
    text, source = setup._source_text, setup._source_path
    if text is not None:
        try:
            if setupfile.parse_setup(text, source or "<setup>").model_dump() == setup.model_dump():
                return text, source or "<setup>"
        except UserError:
            pass
    note = "from a Setup object" if source is None else f"from {source}, changed after loading"
    dumped = yaml.safe_dump(setup.model_dump(mode="json"), sort_keys=False, allow_unicode=True)
    return f"# written by fpse-lab {note}\n{dumped}", source or "<python>"


def setup_schema() -> dict:
    """The JSON schema of setup files (``fpse-lab schema``): every key with its description and unit."""
    return Setup.model_json_schema()

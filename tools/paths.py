"""Where things are: the Modelica sources, the built FMUs, the shipped problem files.

Two layouts: a checkout (tools/ is the package, modelica/ beside it, FMUs in build/fmus) and an
installed distribution (`pip install .`: the Modelica sources ship inside the package as
fatigue_opt/MuscleFatigue, the FMUs are built into the user's cache directory).
"""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable

PACKAGE = Path(__file__).resolve().parent
ROOT = PACKAGE.parent  # the checkout, when the package is one's tools/ folder
_SHIPPED = PACKAGE / "MuscleFatigue"
INSTALLED = (_SHIPPED / "package.mo").is_file()
MODELICA = _SHIPPED if INSTALLED else ROOT / "modelica" / "MuscleFatigue"
PROBLEMS = PACKAGE / "problems"


def fmu_dir() -> Path:
    """Where the FMUs are built: $FATIGUE_OPT_FMUS; else build/fmus of the checkout, or for an
    installed package $XDG_CACHE_HOME/fatigue-opt/fmus (~/.cache/fatigue-opt/fmus)."""
    if os.environ.get("FATIGUE_OPT_FMUS"):
        return Path(os.environ["FATIGUE_OPT_FMUS"])
    if not INSTALLED:
        return ROOT / "build" / "fmus"
    cache = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache) / "fatigue-opt" / "fmus"


def cache_dir() -> Path:
    """build/cache of the checkout, or $FATIGUE_OPT_CACHE: compiled helpers and parsed models."""
    return Path(os.environ.get("FATIGUE_OPT_CACHE", ROOT / "build" / "cache"))


def build_once(folder: Path, marker: str, fill: Callable[[Path], None]) -> Path:
    """`folder`, filled by fill(scratch) in a scratch directory beside it and renamed into place
    whole, unless it holds `marker` already: concurrent processes see all of it or none, and
    one that loses the race keeps the winner's."""
    if not (folder / marker).is_file():
        folder.parent.mkdir(parents=True, exist_ok=True)
        scratch = Path(tempfile.mkdtemp(prefix=".building-", dir=folder.parent))
        try:
            fill(scratch)
            os.rename(scratch, folder)
        except OSError:
            if not (folder / marker).is_file():
                raise
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
    return folder


def replace_bytes(path: Path, data: bytes):
    """Write `path` whole: a concurrent reader sees the old file or all of the new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    partial.write_bytes(data)
    os.replace(partial, path)


def fmu_path(model: str, directory: Path | None = None, version: int = 2) -> Path:
    """The FMU file of `model` (e.g. "ThreeCompartment") for FMI `version` 2 or 3 in `directory`
    (default fmu_dir())."""
    return Path(directory or fmu_dir()) / f"fmi{version}" / f"{model}.fmu"

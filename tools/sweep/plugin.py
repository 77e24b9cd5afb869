"""The worker plugin that puts a study's FMU on every Dask worker (see sweep.worker)."""
from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

from fatigue_opt.sweep.worker import fmu_directory


class FMUPlugin(WorkerPlugin):
    """Writes one FMU into the worker's cache: distributed calls `setup` on every worker when
    the plugin is registered and on each worker that joins later."""

    def __init__(self, model: str, content: bytes, sha256: str):
        self.model, self.content, self.sha256 = model, content, sha256

    def setup(self, worker):
        fmu_directory(self.model, self.content, self.sha256)

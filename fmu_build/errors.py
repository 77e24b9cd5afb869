"""The one exception type of the compiler: a problem in a Modelica source, located."""
from __future__ import annotations


class ModelError(Exception):
    """A Modelica source the compiler cannot turn into an FMU.

    The message names the file and line (when known) and says what is wrong, so the
    build can stop with one line a user can act on.
    """

    def __init__(self, message: str, file: str | None = None, line: int | None = None):
        self.message = message
        self.file = file
        self.line = line
        where = file or "<model>"
        if line is not None:
            where += f":{line}"
        super().__init__(f"{where}: {message}")

"""The one error a bad scenario, start-state or plan file raises: it names the file and the field."""

from pathlib import Path


class ScenarioError(ValueError):
    """A user error in a scenario (or initial-state) file; the message names the file and the field."""

    def __init__(self, file: str | Path, field: str, problem: str):
        self.file = str(file)
        self.field = field
        self.problem = problem
        where = f"{self.file}: {field}: " if field else f"{self.file}: "
        super().__init__(where + problem)


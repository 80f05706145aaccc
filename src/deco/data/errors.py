"""The one error type every reader raises for bad input."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


class DatasetError(ValueError):
    """Bad dataset content: says what was expected, what was found, and where.

    `episode`, `frame` and `path` are kept as attributes so that `skip_bad` can record them.
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | Path | None = None,
        episode: str | int | None = None,
        frame: int | None = None,
    ) -> None:
        self.path = None if path is None else str(path)
        self.episode = episode
        self.frame = frame
        where = []
        if episode is not None:
            where.append(f"episode {episode}")
        if frame is not None:
            where.append(f"frame {frame}")
        if path is not None:
            where.append(f"file {path}")
        self.reason = message
        super().__init__(f"{message} ({', '.join(where)})" if where else message)


@dataclass(frozen=True)
class SkippedEpisode:
    """An episode left out by `skip_bad=True`, with the reason."""

    episode: str  # folder name or LeRobot episode index
    reason: str  # the DatasetError message

    def __str__(self) -> str:
        return f"{self.episode}: {self.reason}"

"""The SITL's ground-truth log (``--log truth.mcap``): one sample per autopilot tick."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any


class TruthLog:
    def __init__(self, path: Path) -> None:
        self.path = path
        self._recorder: Any = None
        from logs.recorder import FlightRecorder  # the logs package owns the MCAP format

        self._recorder = FlightRecorder(path)

    def write(self, sample: Any) -> None:
        self._recorder.write_truth(dataclasses.asdict(sample))

    def close(self) -> None:
        if self._recorder is not None:
            self._recorder.close()
            self._recorder = None

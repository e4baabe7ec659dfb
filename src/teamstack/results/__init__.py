"""Results of a run: the in-memory record, saving and loading a result directory."""

from .store import (RESULT_FORMAT, RESULT_FORMAT_VERSION, GainWindow, ResultNotFoundError, SimulationResult,
                    TaskRecord, atomic_directory, load_result)

__all__ = ["SimulationResult", "TaskRecord", "GainWindow", "load_result", "atomic_directory", "ResultNotFoundError",
           "RESULT_FORMAT", "RESULT_FORMAT_VERSION"]

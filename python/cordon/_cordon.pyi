"""Type stubs of the native module `cordon._cordon` (crates/cordon-py).
The public interface is `cordon` itself; these are its building blocks."""

from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

class ScenarioInputError(ValueError):
    """args: (message, dotted field or "")."""

    field: str

def read_source(arg: str) -> Tuple[str, str]:
    """(text, name) of a scenario file or built-in preset."""

def presets() -> List[str]: ...
def dict_to_toml(d: dict) -> str: ...
def value_to_toml(v: object, key: str) -> str: ...
def check(
    text: str, name: str, law: Optional[str] = None, seed: Optional[int] = None
) -> Tuple[str, str, List[str], List[Tuple[str, str]], Optional[float], float]:
    """(name, law, agent ids, edges, rate or None, duration) of a valid scenario."""

def run(
    text: str, name: str, law: Optional[str] = None, seed: Optional[int] = None
) -> Tuple[str, List[str], List[npt.NDArray[np.float64]]]:
    """(summary.json text, column names, columns)."""

class Table:
    header: List[str]
    wall_seconds: float
    planned_runs: int
    complete: bool
    def columns(self) -> Dict[str, Union[npt.NDArray[np.generic], List[str]]]: ...
    def shard_texts(self) -> Tuple[str, str]: ...
    def write(self, out: str) -> None: ...

def sweep_table(
    text: str,
    name: str,
    runs: int,
    law: Optional[str] = None,
    vary: Sequence[str] = ...,
    threads: Optional[int] = None,
    shard: Optional[Tuple[int, int]] = None,
) -> Table: ...
def sweep_validate(
    text: str, name: str, runs: int, law: Optional[str] = None, vary: Sequence[str] = ...
) -> None: ...
def merge_shards(shards: Sequence[Tuple[str, str, str]]) -> Table: ...

class Stepper:
    t: float
    n: int
    steps: int
    dt: float
    def __init__(self, text: str, name: str, law: Optional[str] = None, seed: Optional[int] = None) -> None: ...
    def step(self, n: int = 1, overrides: Sequence[Tuple[int, Tuple[float, float]]] = ...) -> None: ...
    def positions(self) -> npt.NDArray[np.float64]: ...
    def commands(self) -> npt.NDArray[np.float64]: ...
    def target(self) -> Tuple[Tuple[float, float], Tuple[float, float]]: ...

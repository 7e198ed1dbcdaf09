"""Type stubs of the extension module stereo_servo._core (the Rust simulator)."""

from os import PathLike
from typing import Any, Dict, List, Optional, Tuple, final

__all__ = [
    "Error",
    "ScenarioError",
    "Scenario",
    "Simulator",
    "scenarios",
    "sweeps",
    "run",
    "compare",
    "run_sweep",
    "evaluate",
    "__version__",
]

__version__: str

class Error(Exception):
    """An error of stereo-servo; its message says what is wrong and how to fix it."""

class ScenarioError(Error):
    """A scenario or sweep that cannot be read or is not valid."""

@final
class Scenario:
    @staticmethod
    def load(name_or_path: str, overrides: List[str] = ...) -> "Scenario": ...
    def set(self, key: str, value_toml: str) -> None: ...
    def get(self, key: str) -> Any: ...
    def to_toml(self) -> str: ...
    def copy(self) -> "Scenario": ...
    name: str
    description: str
    seed: int
    dt: float
    duration_s: float
    image_size: Tuple[int, int]
    overrides: List[str]

@final
class Simulator:
    def __new__(cls, scenario: Scenario, external_view: bool = False) -> "Simulator": ...
    def reset(self, seed: Optional[int] = None, scenario: Optional[Scenario] = None) -> None: ...
    def render(
        self, external: bool = False, rgb: bool = False
    ) -> Optional[
        Tuple[
            int,
            int,
            bytes,
            bytes,
            Optional[Tuple[int, int, bytes]],
            Optional[Tuple[bytes, bytes]],
            Optional[Tuple[int, bytes, bytes]],
        ]
    ]: ...
    def truth(self) -> Dict[str, Any]: ...
    def step(
        self, features: Optional[List[List[float]]] = None, twist: Optional[List[float]] = None
    ) -> Optional[Dict[str, Any]]: ...
    def summary(self) -> Dict[str, Any]: ...
    def warnings(self) -> List[str]: ...
    @property
    def phase(self) -> str: ...
    @property
    def done(self) -> bool: ...
    @property
    def steps(self) -> int: ...
    @property
    def steps_taken(self) -> int: ...
    @property
    def renderer(self) -> str: ...
    @staticmethod
    def columns() -> List[str]: ...

def scenarios() -> List[Tuple[str, str]]: ...
def sweeps() -> List[Tuple[str, str]]: ...
def run(
    scenario: Scenario,
    out: Optional[str] = None,
    force: bool = False,
    frames: bool = False,
    video: bool = False,
    hold: bool = False,
    full_frames: bool = False,
) -> Tuple[str, Dict[str, Any]]: ...
def compare(scenario: Scenario, out: Optional[str] = None, force: bool = False) -> Tuple[str, List[Dict[str, Any]]]: ...
def run_sweep(
    name_or_path: str,
    out: Optional[str] = None,
    jobs: int = 1,
    batch: int = 1,
    shard: Tuple[int, int] = (0, 1),
    force: bool = False,
) -> Tuple[str, Dict[str, Any]]: ...
def evaluate(dataset: str, detections: str, out: Optional[str] = None) -> Dict[str, Any]: ...

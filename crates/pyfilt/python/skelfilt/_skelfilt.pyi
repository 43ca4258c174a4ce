import os
from typing import Any, Dict, List, Literal, Optional, Sequence, Tuple, Union, final, overload

import numpy as np
import numpy.typing as npt

__all__ = ["__version__", "Motion", "Pipeline", "Butterworth", "read", "write", "_savgol_segments", "_streaming_lowrank", "_butterworth_complete", "_savgol_complete", "corrupt_array", "score"]

__version__: str

@final
class Motion:
    def __new__(
        cls,
        positions: npt.ArrayLike,
        *,
        rate: Optional[float] = None,
        timestamps: Optional[Sequence[int]] = None,
        names: Optional[Sequence[str]] = None,
        units: str = "m",
        bones: Optional[Sequence[Tuple[int, int]]] = None,
    ) -> Motion: ...
    @property
    def positions(self) -> npt.NDArray[np.float64]: ...
    @property
    def names(self) -> List[str]: ...
    @property
    def rate(self) -> Optional[float]: ...
    @property
    def timestamps(self) -> npt.NDArray[np.int64]: ...
    @property
    def units(self) -> str: ...
    @property
    def bones(self) -> List[Tuple[int, int]]: ...
    @property
    def provenance(self) -> npt.NDArray[np.uint8]: ...
    @property
    def confidence(self) -> Optional[npt.NDArray[np.float64]]: ...
    def __len__(self) -> int: ...
    def to_units(self, units: str) -> Motion: ...
    def resample(self, rate: float) -> Motion: ...
    def gaps(self) -> List[Tuple[str, List[Tuple[int, int, str]]]]: ...

def corrupt_array(
    x: npt.ArrayLike,
    kind: str,
    *,
    seed: int = 0,
    units: str = "m",
    rate: float = 100.0,
    names: Optional[List[str]] = None,
    params: Optional[Dict[str, Any]] = None,
) -> npt.NDArray[np.float64]: ...
def score(
    estimate: npt.ArrayLike,
    truth: npt.ArrayLike,
    *,
    units: str = "m",
    rate: float = 100.0,
    bones: Optional[List[Tuple[int, int]]] = None,
) -> Dict[str, Any]: ...

def read(
    path: Union[str, os.PathLike[str]],
    *,
    stream: Optional[int] = None,
    channel: Literal["raw", "refined"] = "raw",
) -> Motion: ...
def write(path: Union[str, os.PathLike[str]], motion: Motion) -> None: ...

@final
class Pipeline:
    @staticmethod
    def from_toml(
        text: str, *, rate: Optional[float] = None, names: Optional[Sequence[str]] = None, units: str = "m"
    ) -> Pipeline: ...
    @staticmethod
    def preset(
        name: str, *, rate: Optional[float] = None, names: Optional[Sequence[str]] = None, units: str = "m"
    ) -> Pipeline: ...
    @staticmethod
    def presets() -> List[Tuple[str, str]]: ...
    @property
    def name(self) -> str: ...
    @property
    def kinds(self) -> List[str]: ...
    @property
    def lookahead(self) -> Optional[int]: ...
    @property
    def stale_timestamps(self) -> int: ...
    @overload
    def run(
        self,
        x: Motion,
        *,
        rate: Optional[float] = None,
        timestamps: Optional[Sequence[int]] = None,
        return_flags: bool = False,
    ) -> Motion: ...
    @overload
    def run(
        self,
        x: npt.ArrayLike,
        *,
        rate: Optional[float] = None,
        timestamps: Optional[Sequence[int]] = None,
        return_flags: Literal[False] = False,
    ) -> npt.NDArray[np.float64]: ...
    @overload
    def run(
        self,
        x: npt.ArrayLike,
        *,
        rate: Optional[float] = None,
        timestamps: Optional[Sequence[int]] = None,
        return_flags: Literal[True],
    ) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8]]: ...
    @overload
    def run(
        self,
        x: npt.ArrayLike,
        *,
        rate: Optional[float] = None,
        timestamps: Optional[Sequence[int]] = None,
        return_flags: bool,
    ) -> Union[npt.NDArray[np.float64], Tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8]]]: ...
    def update(
        self, frame: npt.ArrayLike, t_ns: Optional[int] = None, *, confidence: Optional[npt.ArrayLike] = None
    ) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8]]: ...
    def reset(self) -> None: ...

@final
class Butterworth:
    def __new__(
        cls, *, fs: float, cutoff: float, order: int = 4, max_gap: Optional[int] = None
    ) -> Butterworth: ...
    @overload
    def update(
        self,
        frame: npt.ArrayLike,
        t_ns: Optional[int] = None,
        *,
        out: Optional[npt.NDArray[np.float64]] = None,
        return_flags: Literal[False] = False,
    ) -> npt.NDArray[np.float64]: ...
    @overload
    def update(
        self,
        frame: npt.ArrayLike,
        t_ns: Optional[int] = None,
        *,
        out: Optional[npt.NDArray[np.float64]] = None,
        return_flags: Literal[True],
    ) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8]]: ...
    @overload
    def update(
        self,
        frame: npt.ArrayLike,
        t_ns: Optional[int] = None,
        *,
        out: Optional[npt.NDArray[np.float64]] = None,
        return_flags: bool,
    ) -> Union[npt.NDArray[np.float64], Tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8]]]: ...
    def reset(self) -> None: ...
    @property
    def stale_timestamps(self) -> int: ...

@overload
def _butterworth_complete(
    x: npt.ArrayLike, *, fs: float, cutoff: float, order: int, return_flags: Literal[False] = False
) -> Optional[npt.NDArray[np.float64]]: ...
@overload
def _butterworth_complete(
    x: npt.ArrayLike, *, fs: float, cutoff: float, order: int, return_flags: bool
) -> Optional[Union[npt.NDArray[np.float64], Tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8]]]]: ...
@overload
def _savgol_complete(
    x: npt.ArrayLike, *, window: int, polyorder: int, deriv: int, fs: float, return_flags: Literal[False] = False
) -> Optional[npt.NDArray[np.float64]]: ...
@overload
def _savgol_complete(
    x: npt.ArrayLike, *, window: int, polyorder: int, deriv: int, fs: float, return_flags: bool
) -> Optional[Union[npt.NDArray[np.float64], Tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8]]]]: ...
def _savgol_segments(
    x: npt.ArrayLike, *, window: int, polyorder: int, deriv: int, fs: float, max_gap: int
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8]]: ...
def _streaming_lowrank(
    x: npt.ArrayLike,
    *,
    method: str,
    window: int,
    lag: int,
    hankel_depth: int,
    max_iterations: int,
    tolerance: float,
    keep_observed: bool = False,
    tau: Optional[float] = None,
    tau_relative: Optional[float] = None,
    step: Optional[float] = None,
    lambda_: Optional[float] = None,
    lambda_relative: Optional[float] = None,
    rho: Optional[float] = None,
    noise: Optional[float] = None,
    noise_gd: Optional[float] = None,
    accelerated: bool = False,
    units: str = "m",
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.uint8], int]: ...

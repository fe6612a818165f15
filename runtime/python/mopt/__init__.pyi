# Type stubs of the mopt package (the extension mopt._mopt and runtime/python/mopt/__init__.py); docs/python.md.
import os
from typing import Any, Dict, Iterator, List, Literal, Mapping, Optional, Sequence, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str
git_revision: str
compiler: str
VOID_CLASS: int
DEFAULT_SPIN_US: int

_Path = Union[str, os.PathLike[str]]

class Error(RuntimeError):
    """The error of the mopt runtime: its message names the file, node, tensor or frame."""

class Model:
    """A loaded, verified, optimised and planned graph (.mopt). Immutable: share it between threads."""

    @staticmethod
    def load(path: str, verify_weights: bool = True, winograd: bool = True, optimize: bool = True,
             reference_kernels: bool = False, isa: str = "") -> Model: ...
    @property
    def path(self) -> str: ...
    @property
    def name(self) -> str: ...
    @property
    def modality(self) -> Literal["camera", "lidar"]: ...
    @property
    def metadata(self) -> Dict[str, Any]:
        """path, name, modality, image_width, image_height, num_stuff, num_thing, params, arena_bytes,
        activation_bytes."""
    @property
    def classes(self) -> List[Dict[str, Any]]:
        """[{id, name, is_thing, rgb: [r, g, b]}], stuff classes first."""
    @property
    def inputs(self) -> List[Dict[str, Any]]: ...
    @property
    def outputs(self) -> List[Dict[str, Any]]: ...
    def inspect(self) -> Dict[str, Any]:
        """What `mopt inspect --json MODEL` prints, as a dict."""

class Session:
    """Runs a Model on one input at a time; one per thread."""

    def __init__(self, model: Model, threads: int = 0, spin_us: int = ...) -> None: ...
    def run(self, inputs: Mapping[str, npt.NDArray[np.float32]], profile: bool = False
            ) -> Dict[str, np.ndarray]: ...
    @property
    def profile(self) -> List[Dict[str, Any]]:
        """Per-node timings of the last profiled run: name, op, output_shape, start_ms, ms, flops, bytes."""
    @property
    def model(self) -> Model: ...

class PanopticFrame:
    """One camera frame's result at the image's size."""

    @property
    def class_map(self) -> npt.NDArray[np.uint8]: ...
    @property
    def track_map(self) -> npt.NDArray[np.int32]: ...
    @property
    def segments(self) -> List[Dict[str, Any]]:
        """[{id, class, class_name, track, is_thing, area, box: (x1, y1, x2, y2), score}]."""
    @property
    def height(self) -> int: ...
    @property
    def width(self) -> int: ...
    @overload
    def to_label_png(self, path: None = None) -> bytes: ...
    @overload
    def to_label_png(self, path: _Path) -> None: ...
    def to_segments_json(self, frame: int = 0, source: str = "") -> str: ...

class LidarFrame:
    """One LiDAR scan's result."""

    @property
    def point_class(self) -> npt.NDArray[np.uint8]: ...
    @property
    def point_track(self) -> npt.NDArray[np.int32]: ...
    @property
    def range_frame(self) -> PanopticFrame: ...
    @property
    def range(self) -> npt.NDArray[np.float32]: ...
    @property
    def segments(self) -> List[Dict[str, Any]]: ...
    @overload
    def to_label(self, path: None = None) -> bytes: ...
    @overload
    def to_label(self, path: _Path) -> None: ...

class Pipeline:
    """Session + preprocessing + MOPT fusion + track association, one frame at a time; one per thread."""

    def __init__(self, model: Model, tracker: Literal["embedding", "mask-iou"] = "embedding", preset: str = "",
                 params: Mapping[str, Union[float, int, bool]] = ...,
                 resize: Literal["letterbox", "crop", "stretch", "error"] = "letterbox", threads: int = 0,
                 spin_us: int = ...) -> None: ...
    @overload
    def step(self, input: npt.NDArray[np.uint8], order: Literal["rgb", "bgr"] = "rgb") -> PanopticFrame: ...
    @overload
    def step(self, input: npt.NDArray[np.float32], order: str = "rgb") -> LidarFrame: ...
    def reset(self, restart_ids: bool = False) -> None:
        """Starts a new sequence; restart_ids=True: track ids start at 1 again."""
    @property
    def timings(self) -> Dict[str, float]:
        """preprocess_ms, network_ms, postops_ms, knn_ms of the last step()."""
    @property
    def height(self) -> int: ...
    @property
    def width(self) -> int: ...
    @property
    def model(self) -> Model: ...

def read_image(path: str, order: Literal["rgb", "bgr"] = "rgb") -> npt.NDArray[np.uint8]: ...
def read_scan(path: str) -> npt.NDArray[np.float32]: ...
def evaluate(gt: _Path, pred: _Path, **options: Any) -> Any:
    """The report `mopt eval --json` writes, as a dict ((report, table) with table=True)."""
def merge(parts: Sequence[Union[_Path, Dict[str, Any], str]], table: bool = False) -> Any:
    """The report of several partial files (or their contents) as one run."""
def synth(out: _Path, lidar: bool = False, **options: Any) -> Dict[str, Any]: ...
def bench(model: Union[Model, _Path], **options: Any) -> Dict[str, Any]: ...
class RunIterator(Iterator[Tuple[str, Union[PanopticFrame, LidarFrame]]]):
    """The frames of a run; the outputs are finalised when it ends, is left early or closed."""

    summary: Optional[Dict[str, Any]]
    def __iter__(self) -> "RunIterator": ...
    def __next__(self) -> Tuple[str, Union[PanopticFrame, LidarFrame]]: ...
    def close(self) -> None:
        """Stops the run here and finalises its outputs."""
    def __enter__(self) -> "RunIterator": ...
    def __exit__(self, *exc: Any) -> None: ...

def run(model: Union[Model, _Path], input: _Path, output: Optional[_Path] = None, *,
        video: Optional[_Path] = None, format: Literal["mopt", "kitti-mots", "all", "semantickitti"] = "mopt",
        overlays: bool = True, segments: bool = True, overlay_format: Literal["auto", "jpg", "png"] = "auto",
        overwrite: bool = False, tracker: str = "embedding", preset: str = "",
        params: Optional[Mapping[str, Union[float, int, bool]]] = None, resize: str = "letterbox",
        threads: int = 0, spin_us: int = ..., camera: int = 0, max_frames: Optional[int] = None,
        on_error: Literal["stop", "skip"] = "stop", sequence_per_image: bool = False,
        progress: Literal["none", "bar", "lines", "auto"] = "none") -> RunIterator:
    """Runs panoptic tracking over any input `mopt run` takes, with `mopt run`'s outputs in `output`."""

"""mopt_export: PanopticTrackNet in PyTorch, export to .mopt (and ONNX), golden fixtures, checkpoint loading."""
from .config import ExportError, ModelConfig

__all__ = ["ExportError", "ModelConfig"]

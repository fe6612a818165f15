"""Model configuration: backbone variants, class sets, input sizes."""
import dataclasses
import math
from typing import List, Optional, Tuple


class ExportError(Exception):
    """Bad input or an unsupported model: the message names the module/file and what is wrong."""


# EfficientNet base stages: (block type, repeats, kernel, first stride, expansion, out channels).
# Stock EfficientNet-B0 table; the '_se0.25' suffix is dropped (no squeeze-excitation, section 1.1).
BASE_STAGES = [
    ("ds", 1, 3, 1, 1, 16),
    ("ir", 2, 3, 2, 6, 24),
    ("ir", 2, 5, 2, 6, 40),
    ("ir", 3, 3, 2, 6, 80),
    ("ir", 3, 5, 1, 6, 112),
    ("ir", 4, 5, 2, 6, 192),
    ("ir", 1, 3, 1, 6, 320),
]
BASE_STEM = 32
BASE_HEAD = 1280

# (width multiplier, depth multiplier). 'tiny' is ours: narrow and one block per stage, for tests and demos.
BACKBONE_VARIANTS = {
    "b0": (1.0, 1.0),
    "b1": (1.0, 1.1),
    "b2": (1.1, 1.2),
    "b3": (1.2, 1.4),
    "b4": (1.4, 1.8),
    "b5": (1.6, 2.2),
    "b6": (1.8, 2.6),
    "b7": (2.0, 3.1),
    "tiny": (0.25, 0.25),
}


def make_divisible(v: float, divisor: int = 8) -> int:
    """geffnet's channel rounding (section 1.2)."""
    new_v = max(divisor, int(v + divisor / 2) // divisor * divisor)
    if new_v < 0.9 * v:
        new_v += divisor
    return new_v


@dataclasses.dataclass
class StageSpec:
    block: str
    repeats: int
    kernel: int
    stride: int
    expansion: int
    out_ch: int


def scaled_stages(width: float, depth: float) -> Tuple[int, List[StageSpec], int]:
    """Stem channels, the scaled stage table and the head channels (section 1.3)."""
    stem = make_divisible(BASE_STEM * width)
    stages = [
        StageSpec(b, int(math.ceil(r * depth)), k, s, e, make_divisible(c * width))
        for (b, r, k, s, e, c) in BASE_STAGES
    ]
    head = make_divisible(BASE_HEAD * width)
    return stem, stages, head


@dataclasses.dataclass
class ClassDef:
    name: str
    is_thing: bool
    color: Tuple[int, int, int]


def _classes(stuff, things):
    return [ClassDef(n, False, c) for n, c in stuff] + [ClassDef(n, True, c) for n, c in things]


# Virtual KITTI 2, project convention: 11 stuff then 3 things, colours from colors.txt (section 10.1).
VKITTI2 = _classes(
    [("Terrain", (210, 0, 200)), ("Sky", (90, 200, 255)), ("Tree", (0, 199, 0)),
     ("Vegetation", (90, 240, 0)), ("Building", (140, 140, 140)), ("Road", (100, 60, 100)),
     ("GuardRail", (250, 100, 255)), ("TrafficSign", (255, 255, 0)), ("TrafficLight", (200, 200, 0)),
     ("Pole", (255, 130, 0)), ("Misc", (80, 80, 80))],
    [("Truck", (160, 60, 60)), ("Car", (255, 127, 80)), ("Van", (0, 139, 139))])

# Cityscapes, stuff first (11 + 8), the usual Cityscapes palette.
CITYSCAPES = _classes(
    [("road", (128, 64, 128)), ("sidewalk", (244, 35, 232)), ("building", (70, 70, 70)),
     ("wall", (102, 102, 156)), ("fence", (190, 153, 153)), ("pole", (153, 153, 153)),
     ("traffic light", (250, 170, 30)), ("traffic sign", (220, 220, 0)),
     ("vegetation", (107, 142, 35)), ("terrain", (152, 251, 152)), ("sky", (70, 130, 180))],
    [("person", (220, 20, 60)), ("rider", (255, 0, 0)), ("car", (0, 0, 142)),
     ("truck", (0, 0, 70)), ("bus", (0, 60, 100)), ("train", (0, 80, 100)),
     ("motorcycle", (0, 0, 230)), ("bicycle", (119, 11, 32))])

# SemanticKITTI in MOPT order (section 9.3); colours from semantic-kitti.yaml (BGR there, RGB here).
SEMANTICKITTI = _classes(
    [("road", (255, 0, 255)), ("parking", (255, 150, 255)), ("sidewalk", (75, 0, 75)),
     ("other-ground", (175, 0, 75)), ("building", (255, 200, 0)), ("fence", (255, 120, 50)),
     ("vegetation", (0, 175, 0)), ("trunk", (135, 60, 0)), ("terrain", (150, 240, 80)),
     ("pole", (255, 240, 150)), ("traffic-sign", (255, 0, 0))],
    [("car", (100, 150, 245)), ("bicycle", (100, 230, 245)), ("motorcycle", (30, 60, 150)),
     ("truck", (80, 30, 180)), ("other-vehicle", (0, 0, 255)), ("person", (255, 30, 30)),
     ("bicyclist", (255, 40, 200)), ("motorcyclist", (150, 30, 90))])

IMAGENET_MEAN = [123.675, 116.28, 103.53]
IMAGENET_STD = [58.395, 57.12, 57.375]
# EfficientPS's test pipelines (Normalize, to_rgb): RGB order, 0..255 scale.
EFFICIENTPS_MEAN = [106.433, 116.617, 119.559]
EFFICIENTPS_STD = [65.496, 67.6, 74.123]
LIDAR_MEAN = [12.12, 10.88, 0.23, -1.04, 0.21]
LIDAR_STD = [12.32, 11.47, 6.91, 0.86, 0.16]
LIDAR_FOV_UP_DEG = 3.0  # HDL-64 (SemanticKITTI)
LIDAR_FOV_DOWN_DEG = -25.0

# RPN anchors per modality: one size (sqrt(area), px) per FPN level P4..P32 and the h/w ratios at every level
# (torchvision AnchorGenerator). Camera: the paper's. LiDAR range images (64x2048, 0.44 deg a row against 0.18
# deg a column) squash objects vertically by 2.5x: cars are 0.14 (side) .. 0.35 (rear) h/w at any distance,
# pedestrians ~1..2, cyclists ~0.5..1; sqrt(area) ~10 (far pedestrian) .. ~110 (a car at 5 m); see
# docs/training.md ("LiDAR anchors").
ANCHOR_DEFAULTS = {
    "camera": ((32, 64, 128, 256), (0.5, 1.0, 2.0)),
    "lidar": ((16, 32, 64, 128), (0.125, 0.25, 0.5, 1.0, 2.0)),
}

# Per class set: classes, modality, channels, mean, std, u_a at the native size, native (H, W).
# u_a: MOPT paper, 375 for VKITTI2 and 32 for SemanticKITTI; 2048 for Cityscapes (EfficientPS).
CLASS_SETS = {
    "vkitti2": dict(classes=VKITTI2, modality="camera", channels=3, mean=IMAGENET_MEAN,
                    std=IMAGENET_STD, u_a=375, native=(375, 1242)),
    "cityscapes": dict(classes=CITYSCAPES, modality="camera", channels=3, mean=IMAGENET_MEAN,
                       std=IMAGENET_STD, u_a=2048, native=(1024, 2048)),
    "semantickitti": dict(classes=SEMANTICKITTI, modality="lidar", channels=5, mean=LIDAR_MEAN,
                          std=LIDAR_STD, u_a=32, native=(64, 2048)),
}


def parse_size(text: str, option: str = "--size") -> Tuple[int, int]:
    """'1248x384' (WxH, as everywhere in mopt: `mopt synth --size`, the runtime's messages) -> (h, w)."""
    try:
        w, h = text.lower().split("x")
        w, h = int(w), int(h)
    except ValueError:
        raise ExportError(f"{option} '{text}': expected WIDTHxHEIGHT, e.g. 1248x384") from None
    if h < 32 or w < 32:
        raise ExportError(f"{option} '{text}': both sides must be at least 32")
    return h, w


def refuse_old_input(text: Optional[str]):
    """The old `--input HxW` spelling is refused with the new one (sizes are WxH everywhere)."""
    if text is None:
        return
    parts = text.lower().split("x")
    new = f"{parts[1]}x{parts[0]}" if len(parts) == 2 and all(p.isdigit() for p in parts) else "WIDTHxHEIGHT"
    raise ExportError(f"--input {text} (HEIGHTxWIDTH) is the old spelling; sizes are WIDTHxHEIGHT everywhere "
                      f"in mopt now: use --size {new}")


def parse_floats(text: Optional[str], what: str):
    """'16,32,64,128' -> (16.0, 32.0, 64.0, 128.0); None stays None."""
    if text is None:
        return None
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ExportError(f"{what} '{text}': expected comma-separated numbers") from None


def pad32(v: int) -> int:
    return (v + 31) // 32 * 32


@dataclasses.dataclass
class ModelConfig:
    arch: str = "b5"
    classes: str = "vkitti2"
    in_channels: Optional[int] = None      # default: from the class set (3 camera, 5 LiDAR)
    num_stuff: Optional[int] = None        # override the class set's split (names become generic)
    num_thing: Optional[int] = None
    input_h: int = 384                     # unpadded input size; the graph pads to /32
    input_w: int = 1248
    max_det: int = 100
    fpn_conv: str = "separable"            # 'separable' (paper) or 'regular' (EfficientPS code)
    # Head widths. None = the defaults of the arch (full: 256/128/1024/128; tiny: 32/16/64/32).
    fpn_channels: Optional[int] = None
    semantic_channels: Optional[int] = None
    semantic_stride: Optional[int] = None  # semantic logits' stride: 4 (paper); 2 adds a stem branch (LiDAR default)
    box_fc: Optional[int] = None
    track_hidden: Optional[int] = None
    embed_dim: int = 32
    # Instance head and input normalisation: 'torchvision' (the default graphs) or 'efficientps' (mmdetection v1
    # box conventions and EfficientPS's mean/std; docs/torchvision_vs_efficientps.md).
    conventions: str = "torchvision"
    rpn_pre_nms_top_n: int = 1000
    rpn_post_nms_top_n: int = 1000
    rpn_nms: float = 0.7
    box_score_thresh: float = 0.5
    box_nms: float = 0.5
    # Post-op parameters (graphs/README.md's table).
    u_s: float = 0.5
    u_p: float = 0.5
    u_a: Optional[int] = None              # default: the class set's value scaled by the input area
    n_t: int = 3
    distance_gate: float = 0.0
    box_iou_weight: float = 0.0
    overlap_thr: float = 0.5
    mask_logit_scale: float = 4.0
    # RPN anchors (None: ANCHOR_DEFAULTS of the class set's modality); one size per FPN level, ratio = h/w.
    anchor_sizes: Optional[Tuple[float, ...]] = None
    anchor_ratios: Optional[Tuple[float, ...]] = None

    def __post_init__(self):
        if self.arch not in BACKBONE_VARIANTS:
            raise ExportError(f"unknown arch '{self.arch}' (known: {', '.join(BACKBONE_VARIANTS)})")
        if self.classes not in CLASS_SETS:
            raise ExportError(f"unknown class set '{self.classes}' (known: {', '.join(CLASS_SETS)})")
        if self.fpn_conv not in ("separable", "regular"):
            raise ExportError(f"fpn_conv '{self.fpn_conv}': expected 'separable' or 'regular'")
        if self.conventions not in ("torchvision", "efficientps"):
            raise ExportError(f"conventions '{self.conventions}': expected 'torchvision' or 'efficientps'")
        cs = CLASS_SETS[self.classes]
        if self.in_channels is None:
            self.in_channels = cs["channels"]
        if self.in_channels not in (3, 5):
            raise ExportError(f"in_channels {self.in_channels}: expected 3 (camera) or 5 (LiDAR)")
        base_stuff = sum(1 for c in cs["classes"] if not c.is_thing)
        base_thing = len(cs["classes"]) - base_stuff
        if self.num_stuff is None:
            self.num_stuff = base_stuff
        if self.num_thing is None:
            self.num_thing = base_thing
        if self.num_stuff < 1 or self.num_thing < 1:
            raise ExportError("num_stuff and num_thing must be >= 1")
        if self.max_det < 1 or self.max_det > 1000:
            raise ExportError(f"max_det {self.max_det}: expected 1..1000")
        if not 0.0 <= self.box_score_thresh < 1.0:
            raise ExportError(f"score threshold {self.box_score_thresh}: expected 0 <= t < 1")
        tiny = self.arch == "tiny"
        if self.fpn_channels is None:
            self.fpn_channels = 32 if tiny else 256
        if self.semantic_channels is None:
            self.semantic_channels = 16 if tiny else 128
        if self.box_fc is None:
            self.box_fc = 64 if tiny else 1024
        if self.track_hidden is None:
            self.track_hidden = 32 if tiny else 128
        modality = "lidar" if self.in_channels == 5 else "camera"
        if self.semantic_stride is None:
            self.semantic_stride = 2 if modality == "lidar" else 4
        if self.semantic_stride not in (2, 4):
            raise ExportError(f"semantic_stride {self.semantic_stride}: expected 4 or 2")
        if self.anchor_sizes is None:
            self.anchor_sizes = ANCHOR_DEFAULTS[modality][0]
        if self.anchor_ratios is None:
            self.anchor_ratios = ANCHOR_DEFAULTS[modality][1]
        self.anchor_sizes = tuple(float(v) if float(v) != int(v) else int(v) for v in self.anchor_sizes)
        self.anchor_ratios = tuple(float(v) for v in self.anchor_ratios)
        if len(self.anchor_sizes) != 4 or any(v <= 0 for v in self.anchor_sizes):
            raise ExportError(f"anchor sizes {self.anchor_sizes}: expected 4 positive sizes (P4, P8, P16, P32)")
        if not self.anchor_ratios or any(not (v > 0 and math.isfinite(v)) for v in self.anchor_ratios):
            raise ExportError(f"anchor ratios {self.anchor_ratios}: expected one or more positive h/w ratios")
        if self.u_a is None:
            nh, nw = cs["native"]
            scale = min(1.0, (self.input_h * self.input_w) / float(nh * nw))
            self.u_a = max(1, int(round(cs["u_a"] * scale)))

    @property
    def pad_h(self) -> int:
        return pad32(self.input_h)

    @property
    def pad_w(self) -> int:
        return pad32(self.input_w)

    @property
    def num_classes(self) -> int:
        return self.num_stuff + self.num_thing

    @property
    def modality(self) -> str:
        return "lidar" if self.in_channels == 5 else "camera"

    def class_defs(self) -> List[ClassDef]:
        cs = CLASS_SETS[self.classes]["classes"]
        stuff = [c for c in cs if not c.is_thing]
        things = [c for c in cs if c.is_thing]
        if len(stuff) == self.num_stuff and len(things) == self.num_thing:
            return list(cs)
        # A custom split: generic names, grey colours derived from the id.
        out = []
        for i in range(self.num_classes):
            g = (37 * i) % 256
            out.append(ClassDef(f"class{i}", i >= self.num_stuff, (g, (g * 3) % 256, (g * 7) % 256)))
        return out

    @property
    def box_convention(self):
        """The graph ops' BoxConvention."""
        return "LegacyPlusOne" if self.conventions == "efficientps" else "Aligned"

    def mean_std(self):
        cs = CLASS_SETS[self.classes]
        if self.in_channels == 5:
            return LIDAR_MEAN, LIDAR_STD
        if self.conventions == "efficientps":
            return EFFICIENTPS_MEAN, EFFICIENTPS_STD
        if cs["channels"] == 3:
            return cs["mean"], cs["std"]
        return IMAGENET_MEAN, IMAGENET_STD

    def to_dict(self):
        return dataclasses.asdict(self)

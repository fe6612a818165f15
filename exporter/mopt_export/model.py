"""PanopticTrackNet in PyTorch; docs/exporter.md describes every part.

Module names follow the EfficientPS code (section 11) so checkpoints map almost one to one. The instance head
uses torchvision's detection code (AnchorGenerator, RPN filter_proposals, RoIHeads.postprocess_detections,
LevelMapper) with roi_align(aligned=True); docs/torchvision_vs_efficientps.md lists where that differs from
EfficientPS. The model stays trainable: InPlaceABN uses batch statistics in training mode.
"""
import math
from types import SimpleNamespace
from typing import Dict, List, Optional, Tuple

import torch
import torch.nn as nn
import torch.nn.functional as F
from torchvision.models.detection import _utils as det_utils
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.image_list import ImageList
from torchvision.models.detection.roi_heads import RoIHeads
from torchvision.models.detection.rpn import RegionProposalNetwork, concat_box_prediction_layers
from torchvision.ops import roi_align
from torchvision.ops.poolers import LevelMapper

from . import mmdet_v1
from .config import BACKBONE_VARIANTS, ModelConfig, make_divisible, scaled_stages

LEAKY = 0.01
BACKBONE_EPS = 1e-3
HEAD_EPS = 1e-5
STRIDES = (4, 8, 16, 32)
# The camera defaults (config.ANCHOR_DEFAULTS); a model uses cfg.anchor_sizes / cfg.anchor_ratios.
ANCHOR_SIZES = (32, 64, 128, 256)
ANCHOR_RATIOS = (0.5, 1.0, 2.0)
BOX_WEIGHTS = (10.0, 10.0, 5.0, 5.0)
MASK_POOL_EPS = 1e-6
RESIDUAL_DAMPING = 0.7  # see init_random


class InPlaceABN(nn.Module):
    """BatchNorm with the inplace_abn inference form: scale = (|gamma| + eps) / sqrt(var + eps) (section 1.5),
    then leaky-ReLU(0.01) or identity."""

    def __init__(self, num_features, eps=HEAD_EPS, momentum=0.1, activation="leaky_relu",
                 activation_param=LEAKY):
        super().__init__()
        if activation not in ("leaky_relu", "identity"):
            raise ValueError(f"InPlaceABN activation '{activation}'")
        self.num_features = num_features
        self.eps = eps
        self.momentum = momentum
        self.activation = activation
        self.activation_param = activation_param
        self.weight = nn.Parameter(torch.ones(num_features))
        self.bias = nn.Parameter(torch.zeros(num_features))
        self.register_buffer("running_mean", torch.zeros(num_features))
        self.register_buffer("running_var", torch.ones(num_features))

    # Set by enable_bn_sync (train.py under torchrun): the batch statistics of training mode are taken over
    # the frames of every rank (an all_reduce), not only this rank's. None: this process's batch only.
    sync_group = None

    def forward(self, x):
        if self.training and self.sync_group is not None:
            x = self._synced_batch_norm(x)
        else:
            x = F.batch_norm(x, self.running_mean, self.running_var, self.weight.abs() + self.eps, self.bias,
                             self.training, self.momentum, self.eps)
        if self.activation == "leaky_relu":
            x = F.leaky_relu(x, self.activation_param)
        return x

    def _synced_batch_norm(self, x):
        """Training-mode batch norm with the mean and (biased) variance of all ranks' inputs: torch 1.13's
        SyncBatchNorm takes CUDA tensors only (and is a plain BatchNorm, not iABN), so this does the same with
        two autograd-aware all_reduces (sum, then the sum of squared deviations: no E[x^2] - E[x]^2
        cancellation). The gradient flows back through both sums to every rank."""
        from torch.distributed.nn.functional import all_reduce
        dims = [0] + list(range(2, x.dim()))
        # float32 statistics under autocast (bf16/fp16 sums of many pixels lose digits).
        xf = x.float() if x.dtype in (torch.float16, torch.bfloat16) else x
        count = torch.tensor([float(xf.numel() // xf.shape[1])], dtype=xf.dtype, device=x.device)
        sums = all_reduce(torch.cat([xf.sum(dims), count]), group=self.sync_group)
        n = sums[-1]
        mean = sums[:-1] / n
        shape = [1, -1] + [1] * (x.dim() - 2)
        dev = xf - mean.view(shape)
        var = all_reduce(dev.pow(2).sum(dims), group=self.sync_group) / n
        with torch.no_grad():  # running statistics as F.batch_norm keeps them (unbiased variance)
            m = self.momentum
            self.running_mean.mul_(1 - m).add_(mean.detach() * m)
            self.running_var.mul_(1 - m).add_(var.detach() * (n / (n - 1).clamp(min=1)) * m)
        scale = (self.weight.abs() + self.eps) / torch.sqrt(var + self.eps)
        return (dev * scale.view(shape) + self.bias.view(shape)).to(x.dtype)

    def extra_repr(self):
        return f"{self.num_features}, eps={self.eps}, activation={self.activation}"


def enable_bn_sync(module: nn.Module, group) -> int:
    """Synchronised batch statistics (over `group`, None for none) for every InPlaceABN under `module`.
    Returns how many."""
    n = 0
    for m in module.modules():
        if isinstance(m, InPlaceABN):
            m.sync_group = group
            n += 1
    return n


def tf_same_pads(in_h, in_w, k, s, d=1):
    """TF 'same' padding (top, left, bottom, right) as geffnet's conv2d_same computes it (section 1.6)."""
    def one(i):
        total = max((math.ceil(i / s) - 1) * s + (k - 1) * d + 1 - i, 0)
        return total // 2, total - total // 2
    t, b = one(in_h)
    l, r = one(in_w)
    return t, l, b, r


class Conv2dSame(nn.Conv2d):
    """geffnet's create_conv2d_pad(padding='same'): static k//2 padding at stride 1, dynamic asymmetric TF
    padding at stride 2. No bias."""

    def __init__(self, cin, cout, k, stride=1, groups=1):
        super().__init__(cin, cout, k, stride=stride, padding=0, groups=groups, bias=False)
        self.dynamic = stride > 1
        if not self.dynamic:
            self.padding = (k // 2, k // 2)

    def pads_for(self, h, w):
        k = self.kernel_size[0]
        if self.dynamic:
            return tf_same_pads(h, w, k, self.stride[0])
        return k // 2, k // 2, k // 2, k // 2

    def forward(self, x):
        if self.dynamic:
            # int(): constants when traced for ONNX (the graph's shapes are static), so the pads fold into the Conv.
            t, l, b, r = self.pads_for(int(x.shape[-2]), int(x.shape[-1]))
            x = F.pad(x, [l, r, t, b])
        return super().forward(x)


class DSBlock(nn.Module):
    """Depthwise-separable block (stage 0): dw -> iABN(leaky) -> pw -> iABN(leaky) [+ x] (section 1.4)."""

    def __init__(self, cin, cout, k, stride):
        super().__init__()
        self.conv_dw = Conv2dSame(cin, cin, k, stride, groups=cin)
        self.bn1 = InPlaceABN(cin, eps=BACKBONE_EPS)
        self.conv_pw = Conv2dSame(cin, cout, 1)
        self.bn2 = InPlaceABN(cout, eps=BACKBONE_EPS)
        self.has_residual = stride == 1 and cin == cout

    def forward(self, x):
        y = self.bn2(self.conv_pw(self.bn1(self.conv_dw(x))))
        return y + x if self.has_residual else y


class IRBlock(nn.Module):
    """MBConv without SE: 1x1 expand -> iABN(leaky) -> kxk dw -> iABN(leaky) -> 1x1 project -> iABN(identity)
    [+ x]. (geffnet applies the first leaky as a separate nn.LeakyReLU: numerically the same.)"""

    def __init__(self, cin, cout, k, stride, expansion):
        super().__init__()
        mid = make_divisible(cin * expansion)
        self.conv_pw = Conv2dSame(cin, mid, 1)
        self.bn1 = InPlaceABN(mid, eps=BACKBONE_EPS)
        self.conv_dw = Conv2dSame(mid, mid, k, stride, groups=mid)
        self.bn2 = InPlaceABN(mid, eps=BACKBONE_EPS)
        self.conv_pwl = Conv2dSame(mid, cout, 1)
        self.bn3 = InPlaceABN(cout, eps=BACKBONE_EPS, activation="identity")
        self.has_residual = stride == 1 and cin == cout

    def forward(self, x):
        y = self.bn2(self.conv_dw(self.bn1(self.conv_pw(x))))
        y = self.bn3(self.conv_pwl(y))
        return y + x if self.has_residual else y


class EfficientNetBackbone(nn.Module):
    """Modified EfficientNet (section 1). forward returns every stage output, the stem and the head."""

    def __init__(self, arch, in_channels):
        super().__init__()
        width, depth = BACKBONE_VARIANTS[arch]
        stem, stages, head = scaled_stages(width, depth)
        self.conv_stem = Conv2dSame(in_channels, stem, 3, 2)
        self.bn1 = InPlaceABN(stem, eps=BACKBONE_EPS)
        blocks = []
        cin = stem
        for st in stages:
            stage = []
            for i in range(st.repeats):
                stride = st.stride if i == 0 else 1
                if st.block == "ds":
                    stage.append(DSBlock(cin, st.out_ch, st.kernel, stride))
                else:
                    stage.append(IRBlock(cin, st.out_ch, st.kernel, stride, st.expansion))
                cin = st.out_ch
            blocks.append(nn.Sequential(*stage))
        self.blocks = nn.Sequential(*blocks)
        self.conv_head = Conv2dSame(cin, head, 1)
        self.bn2 = InPlaceABN(head, eps=BACKBONE_EPS)
        # FPN inputs: stage 1 (s4), stage 2 (s8), stage 4 (s16), head (s32) (section 1.3).
        self.out_channels = [stages[1].out_ch, stages[2].out_ch, stages[4].out_ch, head]

    def forward(self, x) -> Dict[str, torch.Tensor]:
        out = {}
        x = self.bn1(self.conv_stem(x))
        out["backbone.stem"] = x
        for i, stage in enumerate(self.blocks):
            x = stage(x)
            out[f"backbone.stage{i}"] = x
        out["backbone.head"] = self.bn2(self.conv_head(x))
        return out


class ConvModule(nn.Module):
    """mmcv ConvModule: conv without bias -> iABN(leaky, eps 1e-5)."""

    def __init__(self, cin, cout, k, padding=0, dilation=(1, 1), groups=1):
        super().__init__()
        self.conv = nn.Conv2d(cin, cout, k, padding=padding, dilation=dilation, groups=groups, bias=False)
        self.bn = InPlaceABN(cout)

    def forward(self, x):
        return self.bn(self.conv(x))


class SepConvModule(nn.Module):
    """DepthwiseSeparableConvModule: dw kxk + iABN -> pw 1x1 + iABN, both leaky (section 3)."""

    def __init__(self, cin, cout, k=3, dilation=(1, 1)):
        super().__init__()
        pad = (dilation[0] * (k // 2), dilation[1] * (k // 2))
        self.depthwise_conv = ConvModule(cin, cin, k, padding=pad, dilation=dilation, groups=cin)
        self.pointwise_conv = ConvModule(cin, cout, 1)

    def forward(self, x):
        return self.pointwise_conv(self.depthwise_conv(x))


class TwoWayFPN(nn.Module):
    """2-way FPN (section 2). lateral_convs_bottom[k] is applied to input level 3 - k, as in EfficientPS."""

    def __init__(self, in_channels, out_ch, fpn_conv="separable"):
        super().__init__()
        n = len(in_channels)
        self.lateral_convs_top = nn.ModuleList([ConvModule(c, out_ch, 1) for c in in_channels])
        self.lateral_convs_bottom = nn.ModuleList([ConvModule(in_channels[n - 1 - k], out_ch, 1)
                                                   for k in range(n)])
        if fpn_conv == "separable":
            self.fpn_convs = nn.ModuleList([SepConvModule(out_ch, out_ch) for _ in range(n)])
        else:
            self.fpn_convs = nn.ModuleList([ConvModule(out_ch, out_ch, 3, padding=1) for _ in range(n)])

    def forward(self, feats: List[torch.Tensor]) -> List[torch.Tensor]:
        n = len(feats)
        top = [self.lateral_convs_top[i](feats[i]) for i in range(n)]
        bot = [self.lateral_convs_bottom[n - 1 - i](feats[i]) for i in range(n)]
        for i in range(n - 1, 0, -1):
            top[i - 1] = top[i - 1] + F.interpolate(top[i], size=top[i - 1].shape[-2:], mode="nearest")
        for i in range(0, n - 1):
            bot[i + 1] = bot[i + 1] + F.interpolate(bot[i], size=bot[i + 1].shape[-2:], mode="nearest")
        return [self.fpn_convs[i](top[i] + bot[i]) for i in range(n)]


def bilinear(x, size):
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x, size=tuple(size), mode="bilinear", align_corners=False)


DPC_DILATIONS = [(1, 6), (1, 1), (6, 21), (18, 15), (6, 3)]
# Input of each DPC branch: -1 = the DPC input, else the branch index (section 3).
DPC_INPUTS = [-1, 0, 0, 0, 3]


class DPC(nn.Module):
    def __init__(self, cin, cout):
        super().__init__()
        self.convs = nn.ModuleList([SepConvModule(cin, cin, 3, d) for d in DPC_DILATIONS])
        self.conv = ConvModule(cin * 5, cout, 1)

    def forward(self, x):
        outs = []
        for conv, src in zip(self.convs, DPC_INPUTS):
            outs.append(conv(x if src < 0 else outs[src]))
        return self.conv(torch.cat(outs, 1))


class LSFE(nn.Module):
    def __init__(self, cin, cout):
        super().__init__()
        self.convs = nn.ModuleList([SepConvModule(cin, cout), SepConvModule(cout, cout)])

    def forward(self, x):
        return self.convs[1](self.convs[0](x))


class MC(nn.Module):
    """Mismatch correction: two sepconvs, then bilinear x2 (align_corners=False)."""

    def __init__(self, ch):
        super().__init__()
        self.convs = nn.ModuleList([SepConvModule(ch, ch), SepConvModule(ch, ch)])

    def forward(self, x):
        x = self.convs[1](self.convs[0](x))
        return bilinear(x, (2 * x.shape[-2], 2 * x.shape[-1]))


class SemanticHead(nn.Module):
    """The paper's head (logits at stride 4). With stem_ch > 0 (output stride 2, the LiDAR default) a stride-2
    branch from the backbone stem adds its own logits to the upsampled ones: at stride 4 a pole or a sign is
    under one cell of the 64-row range image."""

    def __init__(self, in_ch, ch, num_classes, stem_ch=0):
        super().__init__()
        self.lateral_convs_ss = nn.ModuleList([DPC(in_ch, ch), DPC(in_ch, ch)])   # 0: P32, 1: P16
        self.lateral_convs_ls = nn.ModuleList([LSFE(in_ch, ch), LSFE(in_ch, ch)])  # 0: P8, 1: P4
        self.aligning_convs = nn.ModuleList([MC(ch), MC(ch)])
        self.conv_logits = nn.Conv2d(4 * ch, num_classes, 1)
        if stem_ch:
            self.fine_lateral = ConvModule(stem_ch, ch, 1)
            self.fine_conv = SepConvModule(ch, ch)
            self.fine_logits = nn.Conv2d(ch, num_classes, 1)

    def forward(self, p: List[torch.Tensor], out_size: Tuple[int, int], stem: Optional[torch.Tensor] = None):
        p4, p8, p16, p32 = p
        d32 = self.lateral_convs_ss[0](p32)
        d16 = self.lateral_convs_ss[1](p16)
        m8 = self.aligning_convs[0](d16 + bilinear(d32, d16.shape[-2:]))
        l8 = self.lateral_convs_ls[0](p8)
        l8 = l8 + bilinear(m8, l8.shape[-2:])
        m4 = self.aligning_convs[1](l8)
        l4 = self.lateral_convs_ls[1](p4)
        l4 = l4 + bilinear(m4, l4.shape[-2:])
        s4 = l4.shape[-2:]
        cat = torch.cat([l4, bilinear(l8, s4), bilinear(d16, s4), bilinear(d32, s4)], 1)
        logits = self.conv_logits(cat)
        if hasattr(self, "fine_logits"):
            s2 = stem.shape[-2:]
            fine = self.fine_conv(self.fine_lateral(stem) + bilinear(l4, s2))
            logits = bilinear(logits, s2) + self.fine_logits(fine)
            logits = bilinear(logits, (2 * s2[0], 2 * s2[1]))
        else:
            logits = bilinear(logits, (4 * s4[0], 4 * s4[1]))
        # Cropped (not resized) to the unpadded size (a project decision: the paper does not say).
        return logits[:, :, : out_size[0], : out_size[1]]


class RPNHead(nn.Module):
    """Shared RPN head: 3x3 conv with bias + ReLU, 1x1 cls (A), 1x1 reg (4A, anchor-major)."""

    def __init__(self, ch, num_anchors):
        super().__init__()
        self.rpn_conv = nn.Conv2d(ch, ch, 3, padding=1)
        self.rpn_cls = nn.Conv2d(ch, num_anchors, 1)
        self.rpn_reg = nn.Conv2d(ch, 4 * num_anchors, 1)

    def forward(self, feats):
        logits, deltas = [], []
        for f in feats:
            t = F.relu(self.rpn_conv(f))
            logits.append(self.rpn_cls(t))
            deltas.append(self.rpn_reg(t))
        return logits, deltas


class MultiLevelRoIAlign(nn.Module):
    """torchvision MultiScaleRoIAlign's level rule (LevelMapper: canonical 224, level 4, levels 2..5) with
    roi_align(aligned=True), sampling_ratio 2. No parameters."""

    def __init__(self, output_size, strides=STRIDES, sampling_ratio=2, legacy=False):
        super().__init__()
        self.output_size = output_size
        self.strides = strides
        self.sampling_ratio = sampling_ratio
        self.legacy = legacy  # EfficientPS's extractor and kernel (mmdet_v1.legacy_roi_align)
        k_min = int(round(math.log2(strides[0])))
        self.mapper = LevelMapper(k_min, k_min + len(strides) - 1, canonical_scale=224, canonical_level=4,
                                  eps=1e-6)

    def forward(self, boxes, feats):
        if self.legacy:
            return mmdet_v1.legacy_roi_align(boxes, feats, self.output_size, self.strides, self.sampling_ratio)
        r = boxes.shape[0]
        c = feats[0].shape[1]
        out = feats[0].new_zeros((r, c, self.output_size, self.output_size))
        if r == 0:
            return out
        levels = self.mapper([boxes])
        rois = torch.cat([boxes.new_zeros((r, 1)), boxes], 1)
        for lvl, (feat, stride) in enumerate(zip(feats, self.strides)):
            idx = torch.where(levels == lvl)[0]
            if idx.numel() == 0:
                continue
            out[idx] = roi_align(feat, rois[idx], (self.output_size, self.output_size),
                                 spatial_scale=1.0 / stride, sampling_ratio=self.sampling_ratio, aligned=True)
        return out


class BoxHead(nn.Module):
    """Flatten (torchvision C x 7 x 7 order) -> FC + ReLU -> FC + ReLU -> cls (N+1), reg 4(N+1)."""

    def __init__(self, ch, fc, num_classes):
        super().__init__()
        self.shared_fcs = nn.ModuleList([nn.Linear(ch * 49, fc), nn.Linear(fc, fc)])
        self.fc_cls = nn.Linear(fc, num_classes)
        self.fc_reg = nn.Linear(fc, 4 * num_classes)

    def forward(self, x):
        x = x.flatten(1)
        for fc in self.shared_fcs:
            x = F.relu(fc(x))
        return self.fc_cls(x), self.fc_reg(x)


class MaskHead(nn.Module):
    """4 sepconvs (iABN eps 1e-5, leaky) -> ConvTranspose2d 2x2 s2 + ReLU -> 1x1 conv -> N+1 (section 4.4)."""

    def __init__(self, ch, num_classes):
        super().__init__()
        self.convs = nn.ModuleList([SepConvModule(ch, ch) for _ in range(4)])
        self.upsample = nn.ConvTranspose2d(ch, ch, 2, stride=2)
        self.conv_logits = nn.Conv2d(ch, num_classes, 1)

    def forward(self, x):
        for conv in self.convs:
            x = conv(x)
        return self.conv_logits(F.relu(self.upsample(x)))


class TrackHead(nn.Module):
    """Mask pooling -> FC hidden + LeakyReLU(0.01) -> FC embed_dim * N_thing (a project decision: the paper does not say)."""

    def __init__(self, ch, hidden, embed_dim, num_thing):
        super().__init__()
        self.embed_dim = embed_dim
        self.fc1 = nn.Linear(ch, hidden)
        self.fc2 = nn.Linear(hidden, embed_dim * num_thing)

    @staticmethod
    def mask_pool(mask_logits, feats):
        # sigmoid, then 2x2 max-pool 28 -> 14: soft weights; pooled = sum(w f) / (sum(w) + eps).
        w = F.max_pool2d(torch.sigmoid(mask_logits), 2)
        return (w * feats).sum((2, 3)) / (w.sum((2, 3)) + MASK_POOL_EPS)

    def forward(self, mask_logits, feats, labels):
        x = self.mask_pool(mask_logits, feats)
        x = self.fc2(F.leaky_relu(self.fc1(x), LEAKY))
        # reshape, not view(-1): with zero detections -1 would be ambiguous.
        x = x.reshape(x.shape[0], x.shape[1] // self.embed_dim, self.embed_dim)
        return x[torch.arange(x.shape[0]), labels]


class PanopticTrackNet(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        nt = cfg.num_thing
        ch = cfg.fpn_channels
        self.backbone = EfficientNetBackbone(cfg.arch, cfg.in_channels)
        self.neck = TwoWayFPN(self.backbone.out_channels, ch, cfg.fpn_conv)
        stem_ch = self.backbone.bn1.weight.shape[0] if cfg.semantic_stride == 2 else 0
        self.semantic_head = SemanticHead(ch, cfg.semantic_channels, cfg.num_classes, stem_ch)
        self.rpn_head = RPNHead(ch, len(cfg.anchor_ratios))
        legacy = cfg.conventions == "efficientps"
        self.bbox_roi = MultiLevelRoIAlign(7, legacy=legacy)
        self.mask_roi = MultiLevelRoIAlign(14, legacy=legacy)
        self.bbox_head = BoxHead(ch, cfg.box_fc, nt + 1)
        self.mask_head = MaskHead(ch, nt + 1)
        self.track_head = TrackHead(ch, cfg.track_hidden, cfg.embed_dim, nt)
        # torchvision's proposal and detection procedures, used as the definition the runtime matches.
        # Held outside the module tree so they add no state-dict entries.
        anchors = AnchorGenerator(tuple((s,) for s in cfg.anchor_sizes),
                                  (tuple(cfg.anchor_ratios),) * len(cfg.anchor_sizes))
        self._tv = SimpleNamespace(
            rpn=RegionProposalNetwork(anchors, self.rpn_head, 0.7, 0.3, 256, 0.5,
                                      dict(training=cfg.rpn_pre_nms_top_n, testing=cfg.rpn_pre_nms_top_n),
                                      dict(training=cfg.rpn_post_nms_top_n, testing=cfg.rpn_post_nms_top_n),
                                      cfg.rpn_nms),
            det=SimpleNamespace(box_coder=det_utils.BoxCoder(BOX_WEIGHTS), score_thresh=cfg.box_score_thresh,
                                nms_thresh=cfg.box_nms, detections_per_img=cfg.max_det))
        self._tv.rpn.eval()

    def dense(self, image, out_size=None):
        """Backbone, FPN and semantic head. image: [1, C, H_pad, W_pad]."""
        if out_size is None:
            out_size = (self.cfg.input_h, self.cfg.input_w)
        out = self.backbone(image)
        feats = [out["backbone.stage1"], out["backbone.stage2"], out["backbone.stage4"], out["backbone.head"]]
        p = self.neck(feats)
        for s, t in zip(STRIDES, p):
            out[f"fpn.p{s}"] = t
        out["semantic_logits"] = self.semantic_head(p, out_size, out["backbone.stem"])
        return out

    def proposals(self, image, p, out_size):
        rpn = self._tv.rpn
        logits, deltas = self.rpn_head(p)
        if self.cfg.conventions == "efficientps":
            c = self.cfg
            boxes, scores = mmdet_v1.proposals(logits, deltas, STRIDES, c.anchor_sizes, c.anchor_ratios, out_size[0],
                                               out_size[1], c.rpn_pre_nms_top_n, c.rpn_post_nms_top_n,
                                               c.rpn_post_nms_top_n, c.rpn_nms)
            return boxes, scores, logits, deltas
        images = ImageList(image, [tuple(out_size)])
        anchors = rpn.anchor_generator(images, p)
        num_per_level = [o[0].numel() for o in logits]
        obj, d = concat_box_prediction_layers(logits, deltas)
        props = rpn.box_coder.decode(d.detach(), anchors).view(1, -1, 4)
        boxes, scores = rpn.filter_proposals(props, obj, images.image_sizes, num_per_level)
        return boxes[0], scores[0], logits, deltas

    def forward(self, image, out_size=None) -> Dict[str, torch.Tensor]:
        """Inference for one image. Returns every named tensor (graphs/README.md's names), NCHW."""
        if out_size is None:
            out_size = (self.cfg.input_h, self.cfg.input_w)
        out = self.dense(image, out_size)
        p = [out[f"fpn.p{s}"] for s in STRIDES]
        props, pscores, logits, deltas = self.proposals(image, p, out_size)
        for s, lg, dl in zip(STRIDES, logits, deltas):
            out[f"rpn.objectness_p{s}"] = lg
            out[f"rpn.deltas_p{s}"] = dl
        out["rpn.proposals"] = props
        out["rpn.scores"] = pscores
        box_feats = self.bbox_roi(props, p)
        cls, reg = self.bbox_head(box_feats)
        out["bbox.cls_logits"] = cls
        out["bbox.deltas"] = reg
        if self.cfg.conventions == "efficientps":
            c = self.cfg
            boxes, scores, labels = mmdet_v1.detections(cls, reg, props, BOX_WEIGHTS, c.box_score_thresh, c.box_nms,
                                                        c.max_det, out_size[0], out_size[1])
        else:
            boxes, scores, labels = RoIHeads.postprocess_detections(self._tv.det, cls, reg, [props], [out_size])
            boxes, scores, labels = boxes[0], scores[0], labels[0] - 1  # 0-based thing labels
        out["det_boxes"] = boxes
        out["det_scores"] = scores
        out["det_classes"] = labels.to(torch.int32)
        mask_feats = self.mask_roi(boxes, p)
        all_masks = self.mask_head(mask_feats)
        d = boxes.shape[0]
        mask_logits = all_masks[torch.arange(d), (labels + 1).long()].unsqueeze(1)
        out["mask_logits"] = mask_logits
        out["embeddings"] = self.track_head(mask_logits, mask_feats, labels.long())
        return out


@torch.no_grad()
def init_random(model: PanopticTrackNet, seed: int, calib_size=None):
    """Seeded random weights that give well-scaled, well-conditioned activations: every iABN's running
    statistics are set from one training-mode pass on a seeded random image (momentum 1), its gamma/beta are
    jittered, and residual branches are damped. The box classifier is scaled so that some proposals pass the
    0.5 score threshold."""
    gen = torch.Generator().manual_seed(seed)
    for name, p in model.named_parameters():
        if p.dim() > 1:
            fan_in = p[0].numel() if not isinstance(_owner(model, name), nn.ConvTranspose2d) \
                else p.shape[0] * p.shape[2] * p.shape[3]
            p.copy_(torch.randn(p.shape, generator=gen) * math.sqrt(2.0 / fan_in))
        elif name.endswith(".weight"):  # iABN gamma
            p.copy_(1.0 + 0.2 * torch.randn(p.shape, generator=gen))
        else:
            p.copy_(0.1 * torch.randn(p.shape, generator=gen))
    model.bbox_head.fc_cls.weight.mul_(4.0)
    model.bbox_head.fc_cls.bias[0] = -2.0  # background less likely
    model.rpn_head.rpn_reg.weight.mul_(0.1)
    model.bbox_head.fc_reg.weight.mul_(0.1)
    cfg = model.cfg
    h, w = calib_size or (min(cfg.pad_h, 256), min(cfg.pad_w, 512))
    bns = [m for m in model.modules() if isinstance(m, InPlaceABN)]
    old = [m.momentum for m in bns]
    for m in bns:
        m.momentum = 1.0
    x = torch.randn((2, cfg.in_channels, h, w), generator=gen)
    model.train()
    feats = model.backbone(x)
    p = model.neck([feats["backbone.stage1"], feats["backbone.stage2"], feats["backbone.stage4"],
                    feats["backbone.head"]])
    model.semantic_head(p, (h, w), feats["backbone.stem"])
    # Mask-head statistics from random RoI-sized crops of P4.
    model.mask_head(F.adaptive_avg_pool2d(p[0], 14))
    model.eval()
    for m, mo in zip(bns, old):
        m.momentum = mo
        m.running_var.clamp_(min=1e-3)
    # Then damp the residual branches (linear-bottleneck gamma x 0.7). With every layer renormalised to unit
    # variance, B5's 39 stacked blocks amplify float32 rounding to ~2e-4 of the output (torch f32 vs f64), too
    # close to the 1e-4 parity bound. x0.7 gives ~4e-6 and keeps the deep features input-dependent (x0.25
    # would make stages 3+ nearly constant).
    for mod in model.modules():
        if isinstance(mod, IRBlock):
            mod.bn3.weight.mul_(RESIDUAL_DAMPING)
    return model


def _owner(model, param_name):
    mod = model
    for part in param_name.split(".")[:-1]:
        mod = getattr(mod, part)
    return mod


def build_model(cfg: ModelConfig, seed=0, weights=None) -> PanopticTrackNet:
    model = PanopticTrackNet(cfg)
    init_random(model, seed)
    if weights is not None:
        from .checkpoint import load_checkpoint
        load_checkpoint(model, weights)
    return model.eval()

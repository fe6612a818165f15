"""EfficientPS's instance-head inference (mmdetection v1 conventions), the definition of `--conventions
efficientps`: base anchors centred at (stride - 1) / 2, "+1" box widths in decoding, clipping, IoU and the RoI
level rule, no minimum box size, NMS that suppresses when IoU > thr, and the legacy RoIAlign (roi_end = (x2 + 1) /
stride, no half-pixel shift, no minimum size). docs/torchvision_vs_efficientps.md lists every difference from the
torchvision procedure that the default graphs use. The runtime's ops with convention LegacyPlusOne implement the
same steps in the same order, with the same tie-breaks (score, then index).
"""
import math

import torch
from torchvision.ops import roi_align

DELTA_CLAMP = abs(math.log(16.0 / 1000.0))


def base_anchors(stride, size, ratios):
    """mmdet v1 AnchorGenerator: base size = stride, scale = size / stride, centre 0.5 (base - 1), rounded half to
    even. [A, 4]."""
    base = float(stride)
    c = 0.5 * (base - 1.0)
    out = []
    for r in ratios:
        h_ratio = math.sqrt(r)
        w_ratio = 1.0 / h_ratio
        ws, hs = base * w_ratio * (size / base), base * h_ratio * (size / base)
        out.append([c - 0.5 * (ws - 1.0), c - 0.5 * (hs - 1.0), c + 0.5 * (ws - 1.0), c + 0.5 * (hs - 1.0)])
    return torch.round(torch.tensor(out, dtype=torch.float32))


def grid_anchors(base, height, width, stride):
    """Anchors of one level in (y, x, a) order: [H * W * A, 4]."""
    xs = torch.arange(width, dtype=torch.float32) * stride
    ys = torch.arange(height, dtype=torch.float32) * stride
    sy, sx = torch.meshgrid(ys, xs, indexing="ij")
    shifts = torch.stack([sx, sy, sx, sy], -1).reshape(-1, 1, 4)
    return (shifts + base.reshape(1, -1, 4)).reshape(-1, 4)


def delta2bbox(rois, deltas, stds, image_h, image_w, clamp=DELTA_CLAMP):
    """mmdet v1 delta2bbox (means 0): +1 widths, then clipped to [0, W - 1] x [0, H - 1]."""
    d = deltas * torch.tensor(stds, dtype=deltas.dtype)
    dw = d[:, 2].clamp(-clamp, clamp)
    dh = d[:, 3].clamp(-clamp, clamp)
    px = (rois[:, 0] + rois[:, 2]) * 0.5
    py = (rois[:, 1] + rois[:, 3]) * 0.5
    pw = rois[:, 2] - rois[:, 0] + 1.0
    ph = rois[:, 3] - rois[:, 1] + 1.0
    gw, gh = pw * dw.exp(), ph * dh.exp()
    gx, gy = px + pw * d[:, 0], py + ph * d[:, 1]
    boxes = torch.stack([gx - gw * 0.5 + 0.5, gy - gh * 0.5 + 0.5, gx + gw * 0.5 - 0.5, gy + gh * 0.5 - 0.5], 1)
    lim = torch.tensor([image_w - 1, image_h - 1, image_w - 1, image_h - 1], dtype=boxes.dtype)
    return torch.min(boxes.clamp(min=0.0), lim)


def iou_plus_one(a, b):
    """[N, M] IoU with +1 widths."""
    lt = torch.max(a[:, None, :2], b[None, :, :2])
    rb = torch.min(a[:, None, 2:], b[None, :, 2:])
    wh = (rb - lt + 1.0).clamp(min=0.0)
    inter = wh[..., 0] * wh[..., 1]
    area_a = (a[:, 2] - a[:, 0] + 1.0) * (a[:, 3] - a[:, 1] + 1.0)
    area_b = (b[:, 2] - b[:, 0] + 1.0) * (b[:, 3] - b[:, 1] + 1.0)
    return inter / (area_a[:, None] + area_b[None, :] - inter)


def nms_sorted(boxes, iou_thr, max_keep):
    """Greedy NMS over boxes already in rank order; suppresses IoU > thr. Indices kept, at most max_keep."""
    n = boxes.shape[0]
    if n == 0:
        return torch.zeros(0, dtype=torch.long)
    iou = iou_plus_one(boxes, boxes)
    suppressed = torch.zeros(n, dtype=torch.bool)
    keep = []
    for i in range(n):
        if suppressed[i]:
            continue
        keep.append(i)
        if len(keep) == max_keep:
            break
        suppressed |= iou[i] > iou_thr
    return torch.tensor(keep, dtype=torch.long)


def rank(scores, index):
    """Order by score (descending), ties by index (ascending)."""
    first = torch.argsort(index, stable=True)
    second = torch.sort(scores[first], descending=True, stable=True).indices
    return first[second]


def proposals(logits, deltas, strides, sizes, ratios, image_h, image_w, pre_nms, post_nms, max_num, nms_iou):
    """mmdet v1 RPN test procedure (nms_across_levels False, min_bbox_size 0). logits [1, A, H, W] and deltas
    [1, 4A, H, W] per level. Returns boxes [R, 4] and sigmoid scores [R]."""
    a = len(ratios)
    boxes, scores, flat = [], [], []
    offset = 0
    for lg, dl, stride, size in zip(logits, deltas, strides, sizes):
        _, _, h, w = lg.shape
        obj = lg[0].permute(1, 2, 0).reshape(-1)
        d = dl[0].permute(1, 2, 0).reshape(-1, 4)
        n = obj.numel()
        order = rank(obj, torch.arange(n))[:pre_nms]
        anchors = grid_anchors(base_anchors(stride, size, ratios), h, w, stride)[order]
        b = delta2bbox(anchors, d[order], (1.0, 1.0, 1.0, 1.0), image_h, image_w)
        keep = nms_sorted(b, nms_iou, post_nms)
        boxes.append(b[keep])
        scores.append(torch.sigmoid(obj[order][keep]))
        flat.append(order[keep] + offset)
        offset += n
    boxes, scores, flat = torch.cat(boxes), torch.cat(scores), torch.cat(flat)
    order = rank(scores, flat)[:max_num]
    return boxes[order], scores[order]


def legacy_roi_align(boxes, feats, output_size, strides, sampling_ratio=2):
    """mmdet v1 SingleRoIExtractor (finest_scale 56: level floor(log2(sqrt((w + 1)(h + 1)) / 56 + 1e-6))) with the
    legacy RoIAlign kernel (aligned False). torchvision's aligned kernel starts at x1 / stride - 0.5 and has no
    minimum size; boxes moved by half a stride (x2 by one pixel more) give the legacy start x1 / stride and end
    (x2 + 1) / stride. [R, C, S, S]."""
    r = boxes.shape[0]
    out = feats[0].new_zeros((r, feats[0].shape[1], output_size, output_size))
    if r == 0:
        return out
    scale = torch.sqrt((boxes[:, 2] - boxes[:, 0] + 1.0) * (boxes[:, 3] - boxes[:, 1] + 1.0))
    levels = torch.floor(torch.log2(scale / 56.0 + 1e-6)).clamp(0, len(feats) - 1).long()
    for lvl, (feat, stride) in enumerate(zip(feats, strides)):
        idx = torch.where(levels == lvl)[0]
        if idx.numel() == 0:
            continue
        half = 0.5 * stride
        b = boxes[idx]
        moved = torch.stack([b[:, 0] + half, b[:, 1] + half, b[:, 2] + 1.0 + half, b[:, 3] + 1.0 + half], 1)
        rois = torch.cat([moved.new_zeros((idx.numel(), 1)), moved], 1)
        out[idx] = roi_align(feat, rois, (output_size, output_size), spatial_scale=1.0 / stride,
                             sampling_ratio=sampling_ratio, aligned=True)
    return out


def detections(cls_logits, box_deltas, props, box_weights, score_thr, nms_iou, max_det, image_h, image_w):
    """mmdet v1 bbox test + multiclass_nms: softmax, class-specific decoding (stds = 1 / weights), score > thr,
    per-class NMS, top max_det by score. Labels 0-based over the thing classes."""
    k = cls_logits.shape[1]
    prob = torch.softmax(cls_logits, 1)
    stds = tuple(1.0 / w for w in box_weights)
    boxes, scores, labels, index = [], [], [], []
    r = torch.arange(props.shape[0])
    for c in range(1, k):
        s = prob[:, c]
        sel = torch.where(s > score_thr)[0]
        if sel.numel() == 0:
            continue
        b = delta2bbox(props[sel], box_deltas[sel, 4 * c:4 * c + 4], stds, image_h, image_w)
        idx = r[sel] * (k - 1) + (c - 1)
        order = rank(s[sel], idx)
        keep = order[nms_sorted(b[order], nms_iou, order.numel())]
        boxes.append(b[keep])
        scores.append(s[sel][keep])
        labels.append(torch.full((keep.numel(),), c - 1, dtype=torch.int64))
        index.append(idx[keep])
    if not boxes:
        return props.new_zeros((0, 4)), props.new_zeros((0,)), torch.zeros(0, dtype=torch.int64)
    boxes, scores, labels, index = torch.cat(boxes), torch.cat(scores), torch.cat(labels), torch.cat(index)
    order = rank(scores, index)[:max_det]
    return boxes[order], scores[order], labels[order]

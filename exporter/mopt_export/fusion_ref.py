"""Reference MOPT panoptic fusion in numpy: the oracle for runtime/src/postops/fusion.cc.

The arithmetic follows the C++ code operation for operation (float32 paste, float64 fused logits), so the
parity test can require identical maps. The rules are written out in docs/postops.md.

Run as a script to regenerate the parity fixtures:
    /usr/bin/python3 exporter/mopt_export/fusion_ref.py tests/fixtures/postops
"""
import dataclasses
import math
import os
import struct
import sys

import numpy as np

MASK_SIZE = 28
VOID = 255


@dataclasses.dataclass
class FusionParams:
    u_p: float = 0.5
    overlap_thr: float = 0.5
    mask_logit_scale: float = 4.0
    min_stuff_area: int = 2048
    num_stuff: int = 11
    num_thing: int = 3


@dataclasses.dataclass
class Segment:
    class_id: int
    is_thing: bool
    detection: int  # -1 for stuff
    area: int


def _first_centre_at_or_after(edge, size):
    """First pixel index whose centre (index + 0.5) is >= edge, clamped to [0, size]."""
    e = min(max(float(edge), -1.0), float(size) + 1.0)
    return min(max(int(math.ceil(e - 0.5)), 0), size)


def paste_mask(mask, box, height, width):
    """Pastes 28x28 mask logits into the box region. Returns (r0, c0, pasted float32 [rh, rw]).

    The box region is the pixels whose centre lies in [x1, x2) x [y1, y2). Pixel (i, j) samples the grid at
    u = 28 * ((j + 0.5) - x1) / w - 0.5 (likewise v for rows) bilinearly; cells outside the grid read 0.
    """
    x1, y1, x2, y2 = (np.float32(v) for v in box)
    bw, bh = x2 - x1, y2 - y1
    c0, c1 = _first_centre_at_or_after(x1, width), _first_centre_at_or_after(x2, width)
    r0, r1 = _first_centre_at_or_after(y1, height), _first_centre_at_or_after(y2, height)
    if c1 <= c0 or r1 <= r0:
        return r0, c0, np.zeros((0, 0), np.float32)
    f28, half, one = np.float32(28.0), np.float32(0.5), np.float32(1.0)
    ii = np.arange(r0, r1, dtype=np.float32)
    jj = np.arange(c0, c1, dtype=np.float32)
    v = f28 * ((ii + half) - y1) / bh - half
    u = f28 * ((jj + half) - x1) / bw - half
    vf, uf = np.floor(v), np.floor(u)
    dy, dx = (v - vf).astype(np.float32), (u - uf).astype(np.float32)
    k, l = vf.astype(np.int64), uf.astype(np.int64)
    padded = np.zeros((MASK_SIZE + 2, MASK_SIZE + 2), np.float32)  # zero border: cells outside read 0
    padded[1:-1, 1:-1] = np.asarray(mask, np.float32)
    kk, ll = np.clip(k + 1, 0, MASK_SIZE + 1), np.clip(l + 1, 0, MASK_SIZE + 1)
    kk1, ll1 = np.clip(k + 2, 0, MASK_SIZE + 1), np.clip(l + 2, 0, MASK_SIZE + 1)
    a = padded[kk[:, None], ll[None, :]]
    b = padded[kk[:, None], ll1[None, :]]
    c = padded[kk1[:, None], ll[None, :]]
    d = padded[kk1[:, None], ll1[None, :]]
    dxr, dyc = dx[None, :], dy[:, None]
    top = (one - dxr) * a + dxr * b
    bot = (one - dxr) * c + dxr * d
    pasted = (one - dyc) * top + dyc * bot
    assert pasted.dtype == np.float32
    return r0, c0, pasted


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def fuse(sem, height, width, boxes, scores, classes, masks, params):
    """MOPT fusion of one frame.

    sem: float32 [H_pad, W_pad, C] (NHWC, stuff channels first), cropped to (height, width).
    boxes [D, 4] (x1, y1, x2, y2), scores [D], classes int [D] (thing labels), masks [D, 28, 28].
    Returns (class_map uint8 [H, W], segment_map int32 [H, W] (-1 void), segments).
    """
    S = params.num_stuff
    sem = np.asarray(sem, np.float32)[:height, :width, :]
    C = sem.shape[2]
    assert C == params.num_stuff + params.num_thing
    boxes = np.asarray(boxes, np.float32).reshape(-1, 4)
    scores = np.asarray(scores, np.float32).reshape(-1)
    classes = np.asarray(classes, np.int64).reshape(-1)
    masks = np.asarray(masks, np.float32).reshape(-1, MASK_SIZE, MASK_SIZE)

    sem_arg = np.argmax(sem, axis=2)  # first maximum, like the C++ strict '>'
    if S > 0:
        best = sem[:, :, :S].astype(np.float64).max(axis=2)
    else:
        best = np.full((height, width), -np.inf)
    winner = np.full((height, width), -1, np.int64)
    occupied = np.zeros((height, width), bool)

    cand = [d for d in range(len(scores))
            if scores[d] > np.float32(params.u_p) and boxes[d, 2] - boxes[d, 0] > 0
            and boxes[d, 3] - boxes[d, 1] > 0]
    cand.sort(key=lambda d: -float(scores[d]))  # stable: ties keep the lower index first
    kept = []
    for d in cand:
        r0, c0, pasted = paste_mask(masks[d], boxes[d], height, width)
        rh, rw = pasted.shape
        m = pasted > 0
        area = int(m.sum())
        inter = int((m & occupied[r0:r0 + rh, c0:c0 + rw]).sum())
        if area > 0 and inter / area > float(np.float32(params.overlap_thr)):
            continue
        k = len(kept)
        kept.append(d)
        occupied[r0:r0 + rh, c0:c0 + rw] |= m
        bd = (np.float32(params.mask_logit_scale) * pasted).astype(np.float64)
        bs = sem[r0:r0 + rh, c0:c0 + rw, S + int(classes[d])].astype(np.float64)
        fused = (_sigmoid(bd) + _sigmoid(bs)) * (bd + bs)
        region_best = best[r0:r0 + rh, c0:c0 + rw]
        win = fused > region_best
        region_best[win] = fused[win]
        winner[r0:r0 + rh, c0:c0 + rw][win] = k

    K = len(kept)
    segments = []
    seg_of = {}
    for k in range(K):
        a = int((winner == k).sum())
        if a == 0:
            continue
        seg_of[('thing', k)] = len(segments)
        segments.append(Segment(S + int(classes[kept[k]]), True, kept[k], a))
    stuff_px = (winner < 0) & (sem_arg < S)
    for c in range(S):
        a = int((stuff_px & (sem_arg == c)).sum())
        if a == 0 or a < params.min_stuff_area:
            continue
        seg_of[('stuff', c)] = len(segments)
        segments.append(Segment(c, False, -1, a))

    segment_map = np.full((height, width), -1, np.int32)
    for (kind, idx), s in seg_of.items():
        if kind == 'thing':
            segment_map[winner == idx] = s
        else:
            segment_map[stuff_px & (sem_arg == idx)] = s
    class_map = np.full((height, width), VOID, np.uint8)
    for s, seg in enumerate(segments):
        class_map[segment_map == s] = seg.class_id
    return class_map, segment_map, segments


def detection_map(segment_map, segments):
    """Per pixel: the detection index of its thing segment, -1 for stuff and void."""
    lut = np.array([seg.detection for seg in segments] + [-1], np.int32)
    return lut[segment_map]  # -1 indexes the trailing -1


# ---- parity fixtures -------------------------------------------------------------------------------------
# Binary layout (little endian): b"MOPTPF01", int32 H_pad W_pad C H W D num_stuff num_thing min_stuff_area,
# float32 u_p overlap_thr mask_logit_scale, int8 semantic logits *16 [H_pad, W_pad, C], float32 boxes [D, 4],
# float32 scores [D], int32 classes [D], int8 mask logits *8 [D, 28, 28], then the expected uint8 class map
# [H, W] and int32 detection map [H, W]. The logits are multiples of 1/16 and 1/8 so that int8 stores them
# exactly (the fixtures stay small) while the pasted and fused values are not quantised.

MAGIC = b"MOPTPF01"


def _random_case(rng, h_pad, w_pad, h, w, num_stuff, num_thing, num_det, min_stuff_area,
                 no_stuff=False):
    C = num_stuff + num_thing
    # Semantic logits: smooth class regions plus noise, as multiples of 1/16.
    yy, xx = np.mgrid[0:h_pad, 0:w_pad]
    sem_q = rng.integers(-40, 40, size=(h_pad, w_pad, C))
    for c in range(C):
        cy, cx = rng.uniform(0, h_pad), rng.uniform(0, w_pad)
        r = rng.uniform(6, 20)
        bump = np.clip(60 * (1 - np.hypot(yy - cy, xx - cx) / r), 0, 60).astype(np.int64)
        sem_q[:, :, c] += bump
    if no_stuff:
        sem_q[:, :, :num_stuff] -= 100
    sem_q = np.clip(sem_q, -127, 127).astype(np.int8)
    boxes, scores, classes, masks_q = [], [], [], []
    for _ in range(num_det):
        bw, bh = rng.uniform(4, w * 0.6), rng.uniform(4, h * 0.6)
        x1, y1 = rng.uniform(-bw * 0.2, w - bw * 0.8), rng.uniform(-bh * 0.2, h - bh * 0.8)
        boxes.append([x1, y1, x1 + bw, y1 + bh])
        scores.append(rng.uniform(0.3, 1.0))
        classes.append(rng.integers(0, num_thing))
        my, mx = np.mgrid[0:MASK_SIZE, 0:MASK_SIZE]
        rad = rng.uniform(6, 14)
        q = (40 * (1 - np.hypot(my - rng.uniform(8, 20), mx - rng.uniform(8, 20)) / rad)).astype(np.int64)
        q += rng.integers(-12, 12, size=q.shape)
        masks_q.append(np.clip(q, -127, 127))
    boxes = np.array(boxes, np.float32).reshape(-1, 4)
    scores = np.array(scores, np.float32)
    classes = np.array(classes, np.int32)
    masks_q = np.array(masks_q, np.int8).reshape(-1, MASK_SIZE, MASK_SIZE)
    params = FusionParams(min_stuff_area=min_stuff_area, num_stuff=num_stuff, num_thing=num_thing)
    return dict(sem_q=sem_q, h=h, w=w, boxes=boxes, scores=scores, classes=classes, masks_q=masks_q,
                params=params)


def _write_case(path, case):
    p = case['params']
    sem = case['sem_q'].astype(np.float32) / np.float32(16)
    masks = case['masks_q'].astype(np.float32) / np.float32(8)
    class_map, segment_map, segments = fuse(sem, case['h'], case['w'], case['boxes'], case['scores'],
                                            case['classes'], masks, p)
    det_map = detection_map(segment_map, segments)
    hp, wp, C = case['sem_q'].shape
    D = len(case['scores'])
    with open(path + '.tmp', 'wb') as f:
        f.write(MAGIC)
        f.write(struct.pack('<9i', hp, wp, C, case['h'], case['w'], D, p.num_stuff, p.num_thing,
                            p.min_stuff_area))
        f.write(struct.pack('<3f', p.u_p, p.overlap_thr, p.mask_logit_scale))
        f.write(case['sem_q'].astype('<i1').tobytes())
        f.write(case['boxes'].astype('<f4').tobytes())
        f.write(case['scores'].astype('<f4').tobytes())
        f.write(case['classes'].astype('<i4').tobytes())
        f.write(case['masks_q'].astype('<i1').tobytes())
        f.write(class_map.astype('u1').tobytes())
        f.write(det_map.astype('<i4').tobytes())
    os.replace(path + '.tmp', path)
    things = sum(s.is_thing for s in segments)
    print(f'{path}: {len(segments)} segments ({things} things), {int((class_map == VOID).sum())} void px')


def write_fixtures(out_dir):
    os.makedirs(out_dir, exist_ok=True)
    rng = np.random.default_rng(20260513)
    cases = [
        # VKITTI2 classes (11 + 3), padded logits cropped to 40 x 60, many overlapping detections.
        _random_case(rng, 48, 64, 40, 60, 11, 3, 8, 40),
        # 3 + 2 classes, no padding, dense detections.
        _random_case(rng, 32, 48, 32, 48, 3, 2, 10, 30),
        # No detections: stuff only, small stuff classes become void.
        _random_case(rng, 32, 32, 30, 31, 4, 2, 0, 60),
        # No stuff pixels: the semantic argmax is a thing everywhere.
        _random_case(rng, 32, 40, 32, 40, 3, 2, 5, 10, no_stuff=True),
    ]
    for n, case in enumerate(cases):
        _write_case(os.path.join(out_dir, f'fusion_case{n}.bin'), case)


if __name__ == '__main__':
    write_fixtures(sys.argv[1] if len(sys.argv) > 1 else 'tests/fixtures/postops')

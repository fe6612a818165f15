"""Hand-computed cases for the numpy fusion reference (exporter/mopt_export/fusion_ref.py)."""
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..'))
from mopt_export import fusion_ref as fr  # noqa: E402


def params(num_stuff, num_thing, min_area=1, **kw):
    return fr.FusionParams(num_stuff=num_stuff, num_thing=num_thing, min_stuff_area=min_area, **kw)


def test_paste_identity_box_reproduces_the_grid():
    mask = np.arange(28 * 28, dtype=np.float32).reshape(28, 28) / 100
    r0, c0, pasted = fr.paste_mask(mask, [0, 0, 28, 28], 28, 28)
    assert (r0, c0) == (0, 0)
    np.testing.assert_array_equal(pasted, mask)


def test_paste_twice_the_size_hand_values():
    # Box 56 wide: u = 28 * (j + 0.5) / 56 - 0.5 = j / 2 - 0.25.
    mask = np.zeros((28, 28), np.float32)
    mask[:, 0] = 1.0
    mask[:, 1] = 3.0
    _, _, pasted = fr.paste_mask(mask, [0, 0, 56, 28], 28, 56)
    row = pasted[5]
    assert row[0] == pytest.approx(0.75 * 1.0)          # u = -0.25: 0.25 * 0 (outside) + 0.75 * m[0]
    assert row[1] == pytest.approx(0.75 * 1 + 0.25 * 3)  # u = 0.25
    assert row[2] == pytest.approx(0.25 * 1 + 0.75 * 3)  # u = 0.75
    assert row[3] == pytest.approx(0.75 * 3)             # u = 1.25: m[1], m[2] = 0
    assert row[5] == 0


def test_paste_box_region_is_pixel_centres_inside_the_box():
    r0, c0, pasted = fr.paste_mask(np.ones((28, 28), np.float32), [2.5, 1.2, 6.5, 3.6], 10, 10)
    assert (r0, c0) == (1, 2)      # row 1 centre 1.5 >= 1.2; column 2 centre 2.5 >= 2.5
    assert pasted.shape == (3, 4)  # rows 1..3 (centre 3.5 < 3.6); columns 2..5 (6.5 is outside)
    # Boxes outside the image or without a pixel centre paste nothing.
    assert fr.paste_mask(np.ones((28, 28)), [20, 20, 30, 30], 10, 10)[2].size == 0
    assert fr.paste_mask(np.ones((28, 28)), [2.6, 2, 3.4, 5], 10, 10)[2].size == 0


def test_single_instance_fused_logit():
    sem = np.zeros((8, 8, 2), np.float32)
    sem[:, :, 0] = 1.0
    masks = np.ones((1, 28, 28), np.float32)
    cm, sm, segs = fr.fuse(sem, 8, 8, [[2, 2, 6, 6]], [0.9], [0], masks, params(1, 1))
    # B_d = 4, B_s = 0: (sigmoid(4) + 0.5) * 4 = 5.93 > 1.
    assert (sigmoid(4) + 0.5) * 4 > 1
    assert [(s.class_id, s.is_thing, s.area) for s in segs] == [(1, True, 16), (0, False, 48)]
    assert (cm[2:6, 2:6] == 1).all() and (cm == 1).sum() == 16
    assert (sm[2:6, 2:6] == 0).all()
    # Stuff logit 7 > 5.93 wins: no thing segment.
    sem[:, :, 0] = 7.0
    _, _, segs = fr.fuse(sem, 8, 8, [[2, 2, 6, 6]], [0.9], [0], masks, params(1, 1))
    assert [s.is_thing for s in segs] == [False]


def sigmoid(x):
    return 1 / (1 + math.exp(-x))


def test_overlap_rule_and_ties():
    sem = np.zeros((8, 8, 2), np.float32)
    masks = np.ones((2, 28, 28), np.float32)
    # Identical boxes: the lower score is fully occupied and dropped.
    _, _, segs = fr.fuse(sem, 8, 8, [[0, 0, 4, 4], [0, 0, 4, 4]], [0.7, 0.9], [0, 0], masks, params(1, 1))
    assert [(s.detection, s.area) for s in segs if s.is_thing] == [(1, 16)]
    # Half overlap: ratio 0.5 is not > 0.5, both kept; ties go to the higher score.
    _, _, segs = fr.fuse(sem, 8, 8, [[0, 0, 4, 4], [2, 0, 6, 4]], [0.7, 0.9], [0, 0], masks, params(1, 1))
    assert [(s.detection, s.area) for s in segs if s.is_thing] == [(1, 16), (0, 8)]
    _, _, segs = fr.fuse(sem, 8, 8, [[0, 0, 4, 4], [2, 0, 6, 4]], [0.7, 0.9], [0, 0], masks,
                         params(1, 1, overlap_thr=0.4))
    assert [(s.detection, s.area) for s in segs if s.is_thing] == [(1, 16)]


def test_degenerate_no_detections():
    sem = np.zeros((4, 6, 3), np.float32)
    sem[:, :3, 0] = 1
    sem[:, 3:5, 2] = 1
    sem[:, 5, 1] = 1
    cm, sm, segs = fr.fuse(sem, 4, 6, np.zeros((0, 4)), [], [], np.zeros((0, 28, 28)), params(2, 1, 5))
    assert [(s.class_id, s.area) for s in segs] == [(0, 12)]
    assert (cm == 255).sum() == 12 and (sm == -1).sum() == 12


def test_degenerate_zero_area_box_and_empty_mask():
    sem = np.zeros((8, 8, 2), np.float32)
    sem[:, :, 1] = 5.0
    # Zero-area boxes are dropped.
    _, _, segs = fr.fuse(sem, 8, 8, [[3, 3, 3, 6], [3, 6, 6, 2]], [0.9, 0.9], [0, 0],
                         np.full((2, 28, 28), 5, np.float32), params(1, 1))
    assert not any(s.is_thing for s in segs)
    # An empty mask (all logits < 0) is kept, occupies nothing, and here wins its box:
    # (sigmoid(-4) + sigmoid(5)) * 1 = 1.011 > 0.
    masks = np.stack([np.full((28, 28), -1, np.float32), np.ones((28, 28), np.float32)])
    _, _, segs = fr.fuse(sem, 8, 8, [[0, 0, 4, 4]] * 2, [0.9, 0.1], [0, 0], masks, params(1, 1))
    assert [(s.detection, s.area) for s in segs] == [(0, 16)]
    # With a full mask behind it (not blocked: the empty mask occupies nothing), the full one wins.
    _, _, segs = fr.fuse(sem, 8, 8, [[0, 0, 4, 4]] * 2, [0.9, 0.8], [0, 0], masks, params(1, 1))
    assert [(s.detection, s.area) for s in segs] == [(1, 16)]


def test_degenerate_no_stuff_pixels():
    sem = np.zeros((6, 6, 3), np.float32)
    sem[:, :, 2] = 3
    cm, _, segs = fr.fuse(sem, 6, 6, [[1, 1, 3, 3]], [0.9], [0], np.full((1, 28, 28), 2, np.float32),
                          params(2, 1))
    assert [(s.class_id, s.area) for s in segs] == [(2, 4)]
    assert (cm == 255).sum() == 32


def test_crop_not_resize():
    sem = np.zeros((6, 8, 2), np.float32)
    ii, jj = np.mgrid[0:6, 0:8]
    sem[..., 0] = (ii + jj) % 2 == 0
    sem[..., 1] = (ii + jj) % 2 == 1
    cm, _, _ = fr.fuse(sem, 4, 5, np.zeros((0, 4)), [], [], np.zeros((0, 28, 28)), params(2, 0))
    np.testing.assert_array_equal(cm, ((ii + jj) % 2)[:4, :5])


def test_fixture_generation_is_deterministic(tmp_path):
    fr.write_fixtures(str(tmp_path))
    here = os.path.join(os.path.dirname(__file__), '..', '..', 'tests', 'fixtures', 'postops')
    for n in range(4):
        name = f'fusion_case{n}.bin'
        with open(tmp_path / name, 'rb') as a, open(os.path.join(here, name), 'rb') as b:
            assert a.read() == b.read(), name

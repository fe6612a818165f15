"""Cityscapes-VPS streaming dataset on a tiny sample written here in the format its preparation script ships:
<split>/img/*_leftImg8bit.png, <split>/panoptic_video/*_gtFine_color.png (RGB segment ids) and
panoptic_gt_<split>_city_vps.json (COCO panoptic, Cityscapes train ids). Frames, classes, void, crowd and track
ids come out as the format means, mini-sequences stay in one video, and the memory does not grow with the
number of frames."""
import json
import os
import pickle
import tracemalloc

import numpy as np
import pytest
import torch
from torchvision.io import write_png

from mopt_export.config import ExportError, ModelConfig
from mopt_export.datasets import (LAYOUTS, TRACK_SHIFT, VOID, CityscapesVpsDataset, detect_layout,
                                  open_dataset)

H, W = 32, 64
ROAD, PERSON, CAR = 0, 11, 13
CAR_A, CAR_B = 26001, 26002  # video 5: car A in frames 5 and 10, car B in frame 15
CAR_C = 0x123456             # video 7: a 24-bit id (B channel used), frames 5 and 15
CROWD, ROAD_ID, UNLISTED = 24000, 7, 99
NAMES = ["road (Straße)", "sidewalk", "building", "wall", "fence", "pole", "traffic light", "traffic sign",
         "vegetation", "terrain", "sky", "person", "rider", "car", "truck", "bus", "train", "motorcycle",
         "bicycle"]


def _rgb(ids):
    """Segment id map -> RGB (id = R + 256 G + 65536 B)."""
    return np.stack([ids & 255, (ids >> 8) & 255, (ids >> 16) & 255], -1).astype(np.uint8)


def _png(array_hwc, path):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    write_png(torch.from_numpy(np.ascontiguousarray(array_hwc)).permute(2, 0, 1).contiguous(), path)


def _frame(video, k):
    """Segment id map and segments_info of labelled frame k of a video: road (stuff) below, unlabelled above,
    a crowd of people, an id the file's segments_info does not list, and the video's cars."""
    ids = np.zeros((H, W), np.int64)
    ids[H // 2:] = ROAD_ID
    ids[20:30, 40:46] = CROWD
    ids[0:3, 60:64] = UNLISTED
    segs = [dict(id=ROAD_ID, category_id=ROAD, iscrowd=0), dict(id=CROWD, category_id=PERSON, iscrowd=1)]
    cars = {(5, 0): CAR_A, (5, 1): CAR_A, (5, 2): CAR_B, (7, 0): CAR_C, (7, 2): CAR_C}
    if (video, k) in cars:
        x = 4 + 3 * k
        ids[10:18, x:x + 8] = cars[(video, k)]
        segs.append(dict(id=cars[(video, k)], category_id=CAR, iscrowd=0))
    if (video, k) == (5, 2):
        ids[2:6, 20:24] = CAR_A  # car A's id in the PNG, not in this file's segments_info: void
    for s in segs:
        s["area"] = int((ids == s["id"]).sum())
    return ids, segs


def _write_vps(root, split="train", videos=(5, 7), frames=3):
    """The official layout: labelled frames 5, 10, 15, ... of each video; annotations in reverse order; a
    non-ASCII category name before them (byte offsets must still hold)."""
    images, annotations = [], []
    for v in videos:
        for k in range(frames):
            f = 5 * (k + 1)
            stem = f"{v:04d}_{f:04d}_frankfurt_000000_{1711 + f:06d}"
            ids, segs = _frame(v, k)
            _png(_rgb(ids), os.path.join(root, split, "panoptic_video", stem + "_gtFine_color.png"))
            img = np.zeros((H, W, 3), np.uint8)
            img[..., 0], img[..., 1], img[..., 2] = v, f, np.arange(W)
            _png(img, os.path.join(root, split, "img", stem + "_leftImg8bit.png"))
            images.append(dict(id=stem, file_name=stem + "_leftImg8bit.png", width=W, height=H))
            annotations.append(dict(image_id=stem, file_name=stem + "_gtFine_color.png", segments_info=segs))
    cats = [dict(id=i, name=n, isthing=int(i >= 11), color=[i, i, i]) for i, n in enumerate(NAMES)]
    with open(os.path.join(root, f"panoptic_gt_{split}_city_vps.json"), "w", encoding="utf-8") as f:
        json.dump(dict(categories=cats, images=images, annotations=annotations[::-1]), f, indent=1,
                  ensure_ascii=False)
    return root


def _cfg():
    return ModelConfig(arch="tiny", classes="cityscapes", input_h=H, input_w=W)


def _pixels(ds, image):
    """Unnormalise an image [3, H, W] back to its uint8 values."""
    mean, std = ds.mean, ds.std
    return (image * torch.tensor(std).view(3, 1, 1) + torch.tensor(mean).view(3, 1, 1)).round().long()


def test_vps_frames_classes_void_crowd_and_tracks(tmp_path):
    root = _write_vps(str(tmp_path / "cityscapes_vps"))
    assert "cityscapes-vps" in LAYOUTS and detect_layout(root) == "cityscapes-vps"
    assert detect_layout(str(tmp_path)) == "cityscapes-vps"  # the folder above cityscapes_vps/ too
    ds = open_dataset(str(tmp_path), _cfg())
    assert isinstance(ds, CityscapesVpsDataset) and [s["name"] for s in ds.sequences] == ["0005", "0007"]
    assert [s["frames"].tolist() for s in ds.sequences] == [[5, 10, 15], [5, 10, 15]]
    assert len(ds) == 2
    s = ds.make_sample(0, 0, None)
    assert s["sequence"] == "0005" and s["images"].shape == (3, 3, H, W)
    px = _pixels(ds, s["images"][1])
    assert px[0, 0, 0] == 5 and px[1, 0, 0] == 10 and px[2, 0, 7] == 7  # video 5, frame 10, the image's RGB
    car = lambda rank: (CAR << TRACK_SHIFT) | rank  # noqa: E731
    for k in range(3):
        sem, t = s["semantic"][k], s["targets"][k]
        assert sem[0, 0] == VOID and sem[31, 0] == ROAD and sem[1, 61] == VOID  # unlabelled 0, unlisted id
        assert sem[25, 42] == PERSON and sem[12, 4 + 3 * k] == CAR  # the crowd keeps its class
        # one instance a frame: the car; the crowd and the road have none
        assert t["labels"].tolist() == [CAR - 11 + 1]
        assert t["boxes"].tolist() == [[4.0 + 3 * k, 10.0, 12.0 + 3 * k, 18.0]]
        assert int(t["masks"].sum()) == 64
    # car A keeps its track over frames 5 and 10; car B (frame 15) is another; A's id unlisted there is void
    assert [t["track_ids"].tolist() for t in s["targets"]] == [[car(1)], [car(1)], [car(2)]]
    assert s["semantic"][2, 3, 21] == VOID
    # video 7: a 24-bit segment id, dense per video; frame 10 has no car
    s7 = ds.make_sample(1, 0, None)
    assert [t["track_ids"].tolist() for t in s7["targets"]] == [[car(1)], [], [car(1)]]
    assert s7["semantic"][1, 12, 7] == VOID


def test_vps_mini_sequences_stay_in_one_video(tmp_path):
    ds = CityscapesVpsDataset(_write_vps(str(tmp_path), frames=5), _cfg(), seed=3, photometric=0.0)
    assert len(ds) == 2 * 3  # 3 windows of 3 labelled frames per video
    for i in range(len(ds)):
        s = ds[(1, i)]  # augmented: one flip and crop for the whole mini-sequence
        video, start = (5, i) if i < 3 else (7, i - 3)
        assert s["sequence"] == f"{video:04d}" and s["start"] == start
        px = [_pixels(ds, s["images"][k]) for k in range(3)]
        assert [int(p[0, 0, 0]) for p in px] == [video] * 3
        assert [int(p[1, 0, 0]) for p in px] == [5 * (start + k + 1) for k in range(3)]
        flipped = [bool(p[2, 0, 0] > p[2, 0, -1]) for p in px]
        assert flipped == [s["aug"]["flip"]] * 3


def test_vps_split_and_errors_name_the_file(tmp_path):
    root = _write_vps(str(tmp_path))
    _write_vps(root, split="val", videos=(1,))
    assert [s["name"] for s in open_dataset(root, _cfg(), split="val").sequences] == ["0001"]
    assert [s["name"] for s in open_dataset(root, _cfg(), layout="cityscapes-vps").sequences] == ["0005", "0007"]
    with pytest.raises(ExportError, match=r"no panoptic_gt_test_city_vps\.json file .*--split test"):
        open_dataset(root, _cfg(), split="test")
    with pytest.raises(ExportError, match="use --classes cityscapes"):
        CityscapesVpsDataset(root, ModelConfig(arch="tiny", input_h=H, input_w=W))
    jpath = os.path.join(root, "panoptic_gt_val_city_vps.json")
    with open(jpath, encoding="utf-8") as f:
        data = json.load(f)
    data["annotations"][0]["segments_info"][0]["category_id"] = 25
    with open(jpath, "w") as f:
        json.dump(data, f)
    with pytest.raises(ExportError, match=r"val_city_vps\.json', annotation '0001_0015_frankfurt_000000_001726_"
                                          r"gtFine_color\.png': segment 7 has category_id 25"):
        open_dataset(root, _cfg(), split="val")
    data["annotations"][0]["segments_info"][0]["category_id"] = ROAD
    data["categories"][13]["isthing"] = 0
    with open(jpath, "w") as f:
        json.dump(data, f)
    with pytest.raises(ExportError, match=r"val_city_vps\.json': category 13 \('car'\) has isthing 0"):
        open_dataset(root, _cfg(), split="val")
    os.remove(os.path.join(root, "train", "img", "0007_0010_frankfurt_000000_001721_leftImg8bit.png"))
    with pytest.raises(ExportError, match=r"0007_0010_frankfurt_000000_001721_leftImg8bit\.png': missing \(the "
                                          r"image of '.*0007_0010_frankfurt_000000_001721_gtFine_color\.png'\)"):
        open_dataset(root, _cfg())


def test_vps_memory_does_not_grow_with_the_frames(tmp_path):
    sizes = {}
    for frames in (4, 16):
        ds = CityscapesVpsDataset(_write_vps(str(tmp_path / f"f{frames}"), frames=frames), _cfg())
        assert ds.frame_count() == 2 * frames
        tracemalloc.start()
        for i in range(len(ds)):
            ds[(0, i)]
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        sizes[frames] = len(pickle.dumps(ds)), peak
    (s4, p4), (s16, p16) = sizes[4], sizes[16]
    # a few bytes a frame (frame index, annotation span), never the pixels or the segments
    assert (s16 - s4) / 24 < 16, (s4, s16)
    assert p16 < 1.3 * p4 + 64 * 1024, (p4, p16)

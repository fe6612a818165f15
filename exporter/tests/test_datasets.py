"""Streaming datasets on small samples written here in the official formats: KITTI-STEP panoptic PNGs, the
Virtual KITTI 2 release (tarballs side by side, palette instance PNGs, textgt tables), SemanticKITTI with an
instance id repeated in two classes and thing points with instance 0. The frames, classes and track ids that
come out are those the format means, and the memory does not grow with the number of frames."""
import os
import pickle
import tracemalloc

import numpy as np
import pytest
import torch
from PIL import Image
from torchvision.io import write_jpeg, write_png

from mopt_export.config import ExportError, ModelConfig
from mopt_export.datasets import (TRACK_SHIFT, VOID, KittiStepDataset, SemanticKittiDataset, VKitti2Dataset,
                                  open_dataset)

H, W = 32, 64


def _png(array_hwc, path):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    write_png(torch.from_numpy(np.ascontiguousarray(array_hwc)).permute(2, 0, 1).contiguous(), path)


# --------------------------------------------------------------------------------------------------- KITTI-STEP

def _write_step(root, sequences=("0000", "0001"), frames=4):
    """Per frame: road (0) below, sky (10) above, a person (11) with instance 300 (G 1, B 44) moving right, a car
    (13) with instance 5, a person with instance 5 too (another object: ids are per class), a rider (12) with
    instance 0 (no instance), a void (255) block."""
    for s in sequences:
        for f in range(frames):
            pan = np.zeros((H, W, 3), np.uint8)
            pan[: H // 2, :, 0] = 10
            pan[H // 2:, :, 0] = 0
            x = 2 + 3 * f
            pan[10:20, x:x + 4] = (11, 1, 44)
            pan[20:28, 30:40] = (13, 0, 5)
            pan[4:8, 50:54] = (11, 0, 5)
            pan[24:30, 50:56] = (12, 0, 0)
            pan[0:2, 0:2] = (255, 0, 0)
            _png(pan, os.path.join(root, "panoptic_maps", "train", s, f"{f:06d}.png"))
            img = (np.arange(H * W * 3, dtype=np.int64).reshape(H, W, 3) % 251).astype(np.uint8)
            _png(img, os.path.join(root, "images", "train", s, f"{f:06d}.png"))
    return root


def _step_cfg():
    return ModelConfig(arch="tiny", classes="cityscapes", input_h=H, input_w=W)


def test_cityscapes_class_set():
    cfg = _step_cfg()
    defs = cfg.class_defs()
    assert cfg.num_stuff == 11 and cfg.num_thing == 8 and len(defs) == 19
    # the order is the Cityscapes train ids: KITTI-STEP's R channel is the class id as it is
    assert [c.name for c in defs][:3] == ["road", "sidewalk", "building"] and defs[10].name == "sky"
    assert [c.name for c in defs if c.is_thing] == ["person", "rider", "car", "truck", "bus", "train",
                                                  "motorcycle", "bicycle"]
    assert defs[11].name == "person" and defs[13].name == "car"


def test_kitti_step_frames_classes_and_tracks(tmp_path):
    root = _write_step(str(tmp_path))
    ds = open_dataset(root, _step_cfg())
    assert isinstance(ds, KittiStepDataset) and [s["name"] for s in ds.sequences] == ["0000", "0001"]
    assert len(ds) == 4  # 2 windows of 3 frames per sequence
    s = ds.make_sample(0, 1, None)
    sem, t = s["semantic"][0], s["targets"][0]
    assert sem[0, 0] == VOID and sem[2, 0] == 10 and sem[31, 0] == 0 and sem[25, 51] == 12
    by_track = dict(zip(t["track_ids"].tolist(), zip(t["labels"].tolist(), t["boxes"].tolist())))
    person300, car5, person5 = (11 << TRACK_SHIFT) | 300, (13 << TRACK_SHIFT) | 5, (11 << TRACK_SHIFT) | 5
    assert set(by_track) == {person300, car5, person5}  # the rider (instance 0) is no instance
    assert by_track[person300] == (1, [5.0, 10.0, 9.0, 20.0])  # frame 1: x = 5; person = thing 1
    assert by_track[car5] == (3, [30.0, 20.0, 40.0, 28.0])  # car = thing 3
    assert by_track[person5] == (1, [50.0, 4.0, 54.0, 8.0])
    assert s["targets"][2]["boxes"][s["targets"][2]["track_ids"].tolist().index(person300)].tolist() == \
        [11.0, 10.0, 15.0, 20.0]  # the same track id two frames later, moved 6 px
    # images: the PNG's RGB normalised with the class set's mean/std
    mean, std = _step_cfg().mean_std()
    assert s["images"][0, 1, 0, 0].item() == pytest.approx((1 - mean[1]) / std[1], rel=1e-6)


def test_kitti_step_errors_name_the_file(tmp_path):
    root = _write_step(str(tmp_path), sequences=("0000",), frames=3)
    with pytest.raises(ExportError, match="use --classes cityscapes"):
        KittiStepDataset(root, ModelConfig(arch="tiny", input_h=H, input_w=W))
    bad = np.zeros((H, W, 3), np.uint8)
    bad[0, 0, 0] = 40
    _png(bad, os.path.join(root, "panoptic_maps", "train", "0000", "000001.png"))
    with pytest.raises(ExportError, match=r"000001\.png': semantic id 40 \(R\) is not a Cityscapes train id"):
        open_dataset(root, _step_cfg()).make_sample(0, 0, None)
    os.remove(os.path.join(root, "images", "train", "0000", "000000.png"))
    with pytest.raises(ExportError, match=r"000000\.png': missing \(the image of"):
        open_dataset(root, _step_cfg()).make_sample(0, 0, None)


# ------------------------------------------------------------------------------------------ Virtual KITTI 2

VK_COLOURS = """Category r g b
Terrain 210 0 200
Sky 90 200 255
Tree 0 199 0
Vegetation 90 240 0
Building 140 140 140
Road 100 60 100
GuardRail 250 100 255
TrafficSign 255 255 0
TrafficLight 200 200 0
Pole 255 130 0
Misc 80 80 80
Truck 160 60 60
Car 255 127 80
Van 1 2 3
Undefined 0 0 0
"""


def _write_vkitti_release(root, scenes=("Scene01", "Scene02"), frames=4):
    """The release's tarballs extracted side by side: vkitti_2.0.3_{rgb,classSegmentation,instanceSegmentation,
    textgt}/SceneNN/clone/...; instance maps as 8-bit palette PNGs (value = trackID + 1). Van's colour in
    colors.txt is (1, 2, 3), not the class set's: the reader must go by name. info.txt: track 0 Car, 1 Van,
    2 Truck."""
    for sc in scenes:
        rel = os.path.join(sc, "clone")
        tg = os.path.join(root, "vkitti_2.0.3_textgt", rel)
        os.makedirs(tg, exist_ok=True)
        with open(os.path.join(tg, "colors.txt"), "w") as f:
            f.write(VK_COLOURS)
        with open(os.path.join(tg, "info.txt"), "w") as f:
            f.write("trackID label model color\n0 Car Sedan4Door Red\n1 Van Minivan Silver\n2 Truck Lorry Blue\n")
        with open(os.path.join(tg, "bbox.txt"), "w") as f:
            f.write("frame cameraID trackID left right top bottom number_pixels truncation_ratio "
                    "occupancy_ratio isMoving\n")
        for fr in range(frames):
            cls = np.zeros((H, W, 3), np.uint8)
            cls[:] = (90, 200, 255)
            cls[H // 2:] = (100, 60, 100)
            ins = np.zeros((H, W), np.uint8)
            x = 4 + 2 * fr
            cls[10:20, x:x + 6] = (255, 127, 80)
            ins[10:20, x:x + 6] = 1
            cls[18:26, 30:40] = (1, 2, 3)
            ins[18:26, 30:40] = 2
            cls[20:30, 50:60] = (160, 60, 60)
            ins[20:30, 50:60] = 3
            cls[0, 0] = (0, 0, 0)
            d = os.path.join(root, "vkitti_2.0.3_classSegmentation", rel, "frames", "classSegmentation", "Camera_0")
            _png(cls, os.path.join(d, f"classgt_{fr:05d}.png"))
            d = os.path.join(root, "vkitti_2.0.3_instanceSegmentation", rel, "frames", "instanceSegmentation",
                             "Camera_0")
            os.makedirs(d, exist_ok=True)
            im = Image.fromarray(ins, mode="P")
            im.putpalette([0, 0, 0, 200, 0, 0, 0, 200, 0, 0, 0, 200] + [0] * (256 * 3 - 12))
            im.save(os.path.join(d, f"instancegt_{fr:05d}.png"))
            d = os.path.join(root, "vkitti_2.0.3_rgb", rel, "frames", "rgb", "Camera_0")
            os.makedirs(d, exist_ok=True)
            write_jpeg(torch.from_numpy(cls).permute(2, 0, 1).contiguous(), os.path.join(d, f"rgb_{fr:05d}.jpg"),
                       quality=95)
    return root


def test_vkitti2_release_layout_textgt_and_palette_instances(tmp_path):
    root = _write_vkitti_release(str(tmp_path))
    with Image.open(os.path.join(root, "vkitti_2.0.3_instanceSegmentation", "Scene01", "clone", "frames",
                                 "instanceSegmentation", "Camera_0", "instancegt_00000.png")) as im:
        assert im.mode == "P"  # as the release ships them
    ds = open_dataset(root, ModelConfig(arch="tiny", input_h=H, input_w=W))
    assert isinstance(ds, VKitti2Dataset) and [s["name"] for s in ds.sequences] == ["Scene01/clone",
                                                                                   "Scene02/clone"]
    s = ds.make_sample(1, 1, None)
    sem, t = s["semantic"][0], s["targets"][0]
    assert sem[0, 0] == VOID and sem[1, 1] == 1 and sem[31, 0] == 5 and sem[20, 35] == 13  # Van by name
    # (class << 16 | PNG value) keys: Truck (11) track 2, Car (12) track 0, Van (13) track 1, from info.txt
    assert t["track_ids"].tolist() == [(11 << 16) | 3, (12 << 16) | 1, (13 << 16) | 2]
    assert t["labels"].tolist() == [1, 2, 3]
    assert t["boxes"].tolist() == [[50.0, 20.0, 60.0, 30.0], [6.0, 10.0, 12.0, 20.0], [30.0, 18.0, 40.0, 26.0]]
    assert s["targets"][2]["boxes"][1].tolist() == [10.0, 10.0, 16.0, 20.0]  # the Car two frames on
    assert s["sequence"] == "Scene02/clone" and s["images"].shape == (3, 3, 32, 64)


def test_vkitti2_track_missing_from_info_txt(tmp_path):
    root = _write_vkitti_release(str(tmp_path), scenes=("Scene01",), frames=3)
    info = os.path.join(root, "vkitti_2.0.3_textgt", "Scene01", "clone", "info.txt")
    with open(info, "w") as f:
        f.write("trackID label model color\n0 Car Sedan4Door Red\n1 Van Minivan Silver\n")
    with pytest.raises(ExportError, match=r"instancegt_00000\.png': track 2 is not in '.*info\.txt'"):
        open_dataset(root, ModelConfig(arch="tiny", input_h=H, input_w=W)).make_sample(0, 0, None)
    os.remove(info)
    with pytest.raises(ExportError, match="no textgt info.txt"):
        open_dataset(root, ModelConfig(arch="tiny", input_h=H, input_w=W))


# --------------------------------------------------------------------------------------------- SemanticKITTI

def _ray(row, col, r, h=64, w=W):
    fu, fd = np.radians(3.0), np.radians(-25.0)
    pitch = fd + (1 - (row + 0.5) / h) * (fu - fd)
    yaw = (2 * (col + 0.5) / w - 1) * np.pi
    return [r * np.cos(pitch) * np.cos(-yaw), r * np.cos(pitch) * np.sin(-yaw), r * np.sin(pitch), 0.2]


def _write_semantickitti(root, sequences=1, frames=3):
    """Instance 7 in class 10 (car) and in class 30 (person): two objects; car points with instance 0; the
    car moves one column a scan."""
    for q in range(sequences):
        d = os.path.join(root, "sequences", f"{q:02d}")
        os.makedirs(os.path.join(d, "velodyne"), exist_ok=True)
        os.makedirs(os.path.join(d, "labels"), exist_ok=True)
        for f in range(frames):
            pts, lab = [], []
            for rr in range(20, 24):
                for cc in range(10 + f, 20 + f):
                    pts.append(_ray(rr, cc, 10)); lab.append((7 << 16) | 10)
            for rr in range(40, 44):
                pts.append(_ray(rr, 40, 6)); lab.append((7 << 16) | 30)
            pts.append(_ray(50, 50, 8)); lab.append(10)       # a car point without an instance
            pts.append(_ray(60, 5, 8)); lab.append(40)        # road
            np.asarray(pts, "<f4").tofile(os.path.join(d, "velodyne", f"{f:06d}.bin"))
            np.asarray(lab, "<u4").tofile(os.path.join(d, "labels", f"{f:06d}.label"))
    return root


def _lidar_cfg():
    return ModelConfig(arch="tiny", classes="semantickitti", input_h=64, input_w=W)


def test_semantickitti_ids_repeated_across_classes_and_instance_0(tmp_path):
    root = _write_semantickitti(str(tmp_path))
    ds = open_dataset(root, _lidar_cfg())
    assert isinstance(ds, SemanticKittiDataset)
    s = ds.make_sample(0, 0, None)
    for k, t in enumerate(s["targets"]):
        tracks = t["track_ids"].tolist()
        assert tracks == [(11 << 16) | 7, (16 << 16) | 7]  # car 7 and person 7: two tracks
        assert t["labels"].tolist() == [1, 6]
        assert t["boxes"][0].tolist() == [10.0 + k, 20.0, 20.0 + k, 24.0]
        assert int(t["masks"][0].sum()) == 40 and not t["masks"][:, 50, 50].any()
    assert s["semantic"][0, 50, 50] == 11 and s["semantic"][0, 60, 5] == 0  # the instance-0 car keeps its class


# ------------------------------------------------------------------------------------------------- memory

def _state_and_peak(ds):
    """(pickled size of the dataset object after reading every sample: what it holds, caches included; peak
    traced Python memory while reading them)."""
    tracemalloc.start()
    for i in range(len(ds)):
        ds[(0, i)]
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return len(pickle.dumps(ds)), peak


@pytest.mark.parametrize("layout", ["kitti-step", "vkitti2", "semantickitti"])
def test_memory_does_not_grow_with_the_frames(tmp_path, layout):
    sizes = {}
    for frames in (4, 16):
        root = str(tmp_path / f"{layout}_{frames}")
        if layout == "kitti-step":
            ds = KittiStepDataset(_write_step(root, frames=frames), _step_cfg())
        elif layout == "vkitti2":
            ds = VKitti2Dataset(_write_vkitti_release(root, frames=frames), ModelConfig(arch="tiny", input_h=H,
                                                                                      input_w=W))
        else:
            ds = SemanticKittiDataset(_write_semantickitti(root, sequences=2, frames=frames), _lidar_cfg())
        assert ds.frame_count() == 2 * frames
        sizes[frames] = _state_and_peak(ds)
    (s4, p4), (s16, p16) = sizes[4], sizes[16]
    # the object: a few bytes a frame (an int32 frame number), never the pixels (a frame here is >= 6 KB)
    assert (s16 - s4) / 24 < 16, (s4, s16)
    # reading 4x the frames does not raise the peak (one mini-sequence at a time; 1.3x for allocator noise)
    assert p16 < 1.3 * p4 + 64 * 1024, (p4, p16)

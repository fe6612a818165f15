"""mopt.Pipeline against `mopt run`: the same frames give byte-identical label PNGs and .label files."""
import threading
import time

import numpy as np
import pytest

import mopt


def label_pngs(out):
    return sorted(p for p in out.glob("*.png"))


def test_camera_step_matches_mopt_run(camera_model, camera_data):
    pipeline = mopt.Pipeline(camera_model)
    want = label_pngs(camera_data["out"])
    assert len(want) == len(camera_data["frames"]) == 4
    for frame_file, png in zip(camera_data["frames"], want):
        image = mopt.read_image(str(frame_file))
        assert image.shape == (375, 1242, 3) and image.dtype == np.uint8
        frame = pipeline.step(image)
        assert frame.to_label_png() == png.read_bytes(), png.name
        seg_json = (camera_data["out"] / "segments" / (png.stem + ".json")).read_text()
        number = int(png.stem)
        assert frame.to_segments_json(number, str(frame_file)) == seg_json


def test_camera_frame_contents(camera_model, camera_data):
    pipeline = mopt.Pipeline(camera_model)
    frames = [pipeline.step(mopt.read_image(str(f))) for f in camera_data["frames"]]
    f = frames[-1]
    assert f.class_map.shape == f.track_map.shape == (375, 1242)
    assert f.class_map.dtype == np.uint8 and f.track_map.dtype == np.int32
    assert (f.height, f.width) == (375, 1242)
    segs = f.segments
    assert segs and {"id", "class", "class_name", "track", "is_thing", "area", "box", "score"} <= set(segs[0])
    things = [s for s in segs if s["is_thing"]]
    assert things and all(s["track"] >= 1 for s in things)
    for s in segs:
        assert s["id"] == s["class"] * 1000 + s["track"]
        assert s["area"] == int(np.sum((f.class_map == s["class"]) & (f.track_map == s["track"])))
    # Tracks persist: the things of the last frame were seen before.
    seen = {s["track"] for s in frames[0].segments if s["is_thing"]}
    assert seen & {s["track"] for s in things}
    # Outputs of earlier frames are not overwritten by later steps.
    first = frames[0].class_map.copy()
    pipeline.step(mopt.read_image(str(camera_data["frames"][0])))
    assert np.array_equal(frames[0].class_map, first)
    t = pipeline.timings
    assert t["network_ms"] > 0 and t["postops_ms"] >= 0 and "preprocess_ms" in t
    assert (pipeline.height, pipeline.width) == (188, 624)


def test_bgr_order_and_strided_rows(camera_model, camera_data):
    rgb = mopt.read_image(str(camera_data["frames"][0]))
    bgr = mopt.read_image(str(camera_data["frames"][0]), order="bgr")
    assert np.array_equal(rgb, bgr[..., ::-1])
    a = mopt.Pipeline(camera_model).step(rgb).to_label_png()
    b = mopt.Pipeline(camera_model).step(bgr, order="bgr").to_label_png()
    assert a == b
    # A crop of a bigger image: rows strided, read in place; the same as a contiguous copy.
    big = np.zeros((400, 1300, 3), np.uint8)
    big[10:385, 20:1262] = rgb
    view = big[10:385, 20:1262]
    assert not view.flags["C_CONTIGUOUS"]
    c = mopt.Pipeline(camera_model).step(view).to_label_png()
    assert c == a


def test_reset_starts_a_new_sequence(camera_model, camera_data):
    p = mopt.Pipeline(camera_model)
    img = mopt.read_image(str(camera_data["frames"][0]))
    first = {s["track"] for s in p.step(img).segments if s["is_thing"]}
    p.reset()
    again = {s["track"] for s in p.step(img).segments if s["is_thing"]}
    assert first and again and not (first & again)  # ids keep counting up


def test_pipeline_options(camera_model, camera_data):
    img = mopt.read_image(str(camera_data["frames"][0]))
    for kw in ({"tracker": "mask-iou"}, {"preset": "paper"}, {"params": {"u_s": 0.6, "window_exact": True}},
               {"resize": "crop"}, {"resize": "stretch"}, {"threads": 1, "spin_us": 0}):
        f = mopt.Pipeline(camera_model, **kw).step(img)
        assert f.class_map.shape == (375, 1242), kw
    with pytest.raises(mopt.Error, match="not the model.s input size"):
        mopt.Pipeline(camera_model, resize="error").step(img)
    with pytest.raises(mopt.Error, match="tracker"):
        mopt.Pipeline(camera_model, tracker="nope")
    with pytest.raises(mopt.Error, match="nope"):
        mopt.Pipeline(camera_model, params={"nope": 1})
    with pytest.raises(TypeError, match=r"params\['u_s'\]"):
        mopt.Pipeline(camera_model, params={"u_s": "high"})


def test_bad_images_raise_named_errors(camera_model):
    p = mopt.Pipeline(camera_model)
    with pytest.raises(TypeError, match="image.*float32"):
        p.step(np.zeros((188, 624, 3), np.float32))
    with pytest.raises(ValueError, match=r"image.*\(188, 624\)"):
        p.step(np.zeros((188, 624), np.uint8))
    with pytest.raises(ValueError, match="image.*shape"):
        p.step(np.zeros((188, 624, 4), np.uint8))
    with pytest.raises(ValueError, match="image is not contiguous"):
        p.step(np.zeros((188, 1248, 3), np.uint8)[:, ::2])
    with pytest.raises(ValueError, match="image is not contiguous"):
        p.step(np.asfortranarray(np.zeros((188, 624, 3), np.uint8)))
    with pytest.raises(TypeError, match="image must be a numpy.ndarray"):
        p.step([[1, 2, 3]])
    with pytest.raises(ValueError, match="order"):
        p.step(np.zeros((188, 624, 3), np.uint8), order="yuv")
    with pytest.raises(TypeError, match="image has dtype float32"):
        p.step(np.zeros((10, 4), np.float32))  # points, for a camera graph


def test_lidar_step_matches_mopt_run(lidar_model, lidar_data):
    p = mopt.Pipeline(lidar_model)
    assert len(lidar_data["scans"]) == 3
    for scan in lidar_data["scans"]:
        points = mopt.read_scan(str(scan))
        assert points.dtype == np.float32 and points.shape[1] == 4
        assert np.array_equal(points, np.fromfile(scan, np.float32).reshape(-1, 4))
        f = p.step(points)
        want = (lidar_data["labels"] / (scan.stem + ".label")).read_bytes()
        assert f.to_label() == want, scan.name
        n = len(points)
        assert f.point_class.shape == f.point_track.shape == (n,)
        assert f.point_class.dtype == np.uint8 and f.point_track.dtype == np.int32
        raw = np.frombuffer(want, np.uint32)
        assert np.array_equal(raw >> 16, f.point_track.astype(np.uint32))
        assert f.range.shape == (64, 2048) and f.range.dtype == np.float32
        assert f.range_frame.class_map.shape == (64, 2048)
        assert f.segments == f.range_frame.segments
    t = p.timings
    assert t["knn_ms"] > 0 and t["network_ms"] > 0


def test_lidar_wider_points_read_in_place(lidar_model, lidar_data):
    points = mopt.read_scan(str(lidar_data["scans"][0]))
    wide = np.concatenate([points, np.ones((len(points), 2), np.float32)], axis=1)
    a = mopt.Pipeline(lidar_model).step(points).to_label()
    b = mopt.Pipeline(lidar_model).step(wide).to_label()
    c = mopt.Pipeline(lidar_model).step(wide[:, :4]).to_label()  # a strided view
    assert a == b == c


def test_bad_points_raise_named_errors(lidar_model, lidar_data):
    p = mopt.Pipeline(lidar_model)
    points = mopt.read_scan(str(lidar_data["scans"][0]))
    with pytest.raises(TypeError, match="points.*float64"):
        p.step(points.astype(np.float64))
    with pytest.raises(ValueError, match=r"points.*\(\d+, 3\)"):
        p.step(np.ascontiguousarray(points[:, :3]))
    with pytest.raises(ValueError, match="points.*shape"):
        p.step(points.reshape(-1))
    with pytest.raises(ValueError, match="points is not contiguous"):
        p.step(np.asfortranarray(points))
    with pytest.raises(ValueError, match="points is empty"):
        p.step(np.zeros((0, 4), np.float32))
    bad = points.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"points\[7\].*non-finite y"):
        p.step(bad)
    bad[7, 1] = np.inf
    with pytest.raises(ValueError, match=r"points\[7\]"):
        p.step(bad)
    with pytest.raises(TypeError, match="points must be a numpy.ndarray"):
        p.step(None)


def test_threads_share_a_model(camera_model, camera_data):
    images = [mopt.read_image(str(f)) for f in camera_data["frames"]] * 2
    pipelines = [mopt.Pipeline(camera_model, threads=1) for _ in range(5)]

    def sequence(p, out):
        p.reset()
        for img in images:
            out.append(p.step(img).to_label_png())

    for p in pipelines:  # warm: the first step of a Pipeline allocates its buffers
        p.step(images[0])
    single = []
    sequence(pipelines[4], single)

    def four_threads():
        results = [[] for _ in range(4)]
        threads = [threading.Thread(target=sequence, args=(p, r)) for p, r in zip(pipelines, results)]
        t0 = time.perf_counter()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        return time.perf_counter() - t0, results

    # The GIL is released in step: four sequences on four threads take less wall time than four times one
    # sequence on one thread. Both are measured back to back, best of three, since the machine may be shared.
    tries = []
    for attempt in range(3):
        parallel, results = four_threads()
        # The four Pipelines have the same history (a warm-up step, then reset before each sequence), so they
        # give the same labels, and the first time those of the single thread (whose Pipeline had the same
        # history then). Track ids keep counting up across reset(), hence the comparison by history.
        for r in results:
            assert r == results[0]
        if attempt == 0:
            assert results[0] == single
        t0 = time.perf_counter()
        for _ in range(4):
            sequence(pipelines[4], [])
        sequential = time.perf_counter() - t0
        tries.append((parallel, sequential))
        if parallel < sequential:
            break
    print("4 threads / 4 x 1 thread (s):", tries)
    assert any(p < s for p, s in tries), f"no overlap: (4 threads, 4 x 1 thread) = {tries}"


def test_one_pipeline_on_two_threads_is_refused(camera_model, camera_data):
    p = mopt.Pipeline(camera_model, threads=1)
    img = mopt.read_image(str(camera_data["frames"][0]))
    errors = []

    def go():
        try:
            for _ in range(5):
                p.step(img)
        except RuntimeError as e:
            errors.append(str(e))

    ts = [threading.Thread(target=go) for _ in range(2)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    # Either the calls did not overlap, or the second one was refused with a clear message.
    assert all("another thread" in e for e in errors)

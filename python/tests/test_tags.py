"""AprilTag targets checked with OpenCV's own detector: the code table, and the tag in rendered frames
where the truth puts it (cv2.aruco shares nothing with the renderer or the built-in detector)."""

from pathlib import Path

import numpy as np
import pytest

import stereo_servo as ss

cv2 = pytest.importorskip("cv2")

TABLE = Path(__file__).resolve().parents[2] / "assets" / "tags" / "tag36h11.txt"
# The tag's corners as OpenCV numbers them (top-left, top-right, bottom-right, bottom-left of the
# printed tag) are these features (the face's corners' numbering): README, "Tags".
FEATURE_OF_OPENCV_CORNER = [0, 3, 2, 1]


def _dictionary():
    return cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)


def test_the_code_table_is_opencvs_36h11():
    codes = [int(line, 16) for line in TABLE.read_text().split("\n") if line and not line.startswith("#")]
    d = _dictionary()
    assert len(codes) == d.bytesList.shape[0] == 587
    for i in range(0, 587, 1):
        img = cv2.aruco.generateImageMarker(d, i, 8)
        bits = (img[1:7, 1:7] > 127).astype(int).ravel()
        assert codes[i] == int("".join(map(str, bits)), 2), f"id {i}"


def _ideal(tag_id, corners, shape, white, black, scale=16):
    """The tag drawn by OpenCV alone at `corners` (OpenCV order, pixel centres at integers): its
    8 x 8 cells warped `scale` times finer with nearest sampling, then averaged over each pixel
    (cv2.INTER_AREA): the exact box filter of the tag, white outside it."""
    h, w = shape
    tag = cv2.aruco.generateImageMarker(_dictionary(), tag_id, 8)
    src = np.array([[0, 0], [8, 0], [8, 8], [0, 8]], np.float32) - 0.5
    dst = ((np.asarray(corners, float) + 0.5) * scale - 0.5).astype(np.float32)
    fine = cv2.warpPerspective(tag, cv2.getPerspectiveTransform(src, dst), (w * scale, h * scale),
                               flags=cv2.INTER_NEAREST, borderValue=255)
    area = cv2.resize(fine, (w, h), interpolation=cv2.INTER_AREA).astype(float) / 255.0
    return np.clip(np.round(black + (white - black) * area), 0, 255).astype(np.uint8)


def test_opencv_finds_the_tag_where_the_truth_puts_it_and_the_loop_grasps_it(measured):
    s = ss.Scenario.load("grasp-moving").set("cube.tag", {"family": "36h11", "id": 7, "size_fraction": 0.8})
    sim = ss.Simulator(s)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementMinAccuracy = 0.001
    params.cornerRefinementMaxIterations = 100
    detector = cv2.aruco.ArucoDetector(_dictionary(), params)
    errors, against_ideal, seen = [], [], 0
    while not sim.done:
        if len(errors) < 400 and int(sim.truth()["step"]) % 12 == 0:
            truth = sim.truth()
            images = sim.render()
            for eye, img in enumerate(images):
                px = truth["pixels"][:, 2 * eye: 2 * eye + 2]
                if not np.isfinite(px).all():
                    continue
                corners, ids, _ = detector.detectMarkers(img)
                assert ids is not None and list(ids.ravel()) == [7], f"step {truth['step']}: {ids}"
                seen += 1
                found = corners[0][0]
                want = px[FEATURE_OF_OPENCV_CORNER]
                errors += list(np.hypot(*(found - want).T))
                # The same detector on the tag drawn by OpenCV alone at the true corners, with the
                # face's levels: what OpenCV's corner refinement gives on an exact image.
                white = float(np.median(img[img > 128]))
                black = float(np.median(img[img < 64]))
                ideal = _ideal(7, want, img.shape, white, black)
                ref, ref_ids, _ = detector.detectMarkers(ideal)
                assert ref_ids is not None
                against_ideal += list(np.hypot(*(found - ref[0][0]).T))
        if sim.step() is None:
            break
    summary = sim.summary()
    assert summary["outcome"] == "grasped", summary["outcome"]
    errors, against_ideal = np.array(errors), np.array(against_ideal)
    assert seen >= 40
    # The rendered tag is where the truth puts it, as OpenCV sees it: its corners on the rendered
    # frames and on exact images of the same tag at the true corners agree within hundredths of
    # a pixel (measured: mean 0.021, 95 % 0.040, max 0.085 px over 184 corners).
    assert np.percentile(against_ideal, 95) < 0.06 and against_ideal.max() < 0.15, against_ideal.max()
    # Against the truth itself OpenCV's sub-pixel corners (cv2.cornerSubPix) carry a bias of their
    # own, the same on the exact images: measured mean 0.20, max 0.43 px.
    assert errors.mean() < 0.25 and errors.max() < 0.5, (errors.mean(), errors.max())
    for name, value in [
        ("opencv_against_truth_mean_px", errors.mean()),
        ("opencv_against_truth_max_px", errors.max()),
        ("opencv_against_ideal_mean_px", against_ideal.mean()),
        ("opencv_against_ideal_p95_px", np.percentile(against_ideal, 95)),
        ("opencv_against_ideal_max_px", against_ideal.max()),
    ]:
        measured(f"tags.{name}", value)

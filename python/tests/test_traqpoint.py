"""Tests of the `traqpoint` Python module (run by CTest with /usr/bin/python3).

The module comes from PYTHONPATH (the build's python/ folder) and the CLI from TRAQPOINT_BIN,
so that the module's features can be compared with `traqpoint extract`'s, bit for bit.
"""
import os
import subprocess
import tempfile
import unittest

import numpy as np

import traqpoint


def textured_image(h=240, w=320, seed=0):
    """A grey image of random rectangles, discs and a smooth ramp: corners at many scales."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w]
    img = (60 + 0.3 * xx + 0.2 * yy).astype(np.float64)
    for _ in range(40):
        x0, y0 = rng.integers(0, w - 20), rng.integers(0, h - 20)
        x1, y1 = x0 + rng.integers(8, 60), y0 + rng.integers(8, 60)
        img[y0:y1, x0:x1] = rng.integers(0, 256)
    for _ in range(15):
        cx, cy, r = rng.integers(0, w), rng.integers(0, h), rng.integers(5, 25)
        img[(xx - cx) ** 2 + (yy - cy) ** 2 < r * r] = rng.integers(0, 256)
    img = np.clip(img, 0, 255).astype(np.uint8)
    return np.stack([img, np.roll(img, 3, axis=1), img // 2 + 64], axis=2)


def write_ppm(path, rgb):
    h, w, _ = rgb.shape
    with open(path, "wb") as f:
        f.write(b"P6\n%d %d\n255\n" % (w, h))
        f.write(np.ascontiguousarray(rgb).tobytes())


class ExtractorTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        traqpoint.set_num_threads(1)
        cls.extractor = traqpoint.Extractor(model="auto", max_keypoints=512)
        cls.image = textured_image()

    def test_shipped_model_is_found(self):
        path = traqpoint.shipped_model_path()
        self.assertTrue(path.endswith("traqpoint-s.tqp"), path)
        self.assertTrue(os.path.isfile(path))

    def test_extract_returns_numpy_arrays_of_the_documented_shapes(self):
        f = self.extractor.extract(self.image)
        n = f["keypoints"].shape[0]
        self.assertGreater(n, 100)
        self.assertLessEqual(n, 512)
        self.assertEqual(f["keypoints"].shape, (n, 2))
        self.assertEqual(f["keypoints"].dtype, np.float32)
        self.assertEqual(f["scores"].shape, (n,))
        self.assertEqual(f["descriptors"].shape[0], n)
        self.assertEqual(f["descriptors"].dtype, np.float32)
        self.assertEqual(f["image_size"], (320, 240))
        norms = np.linalg.norm(f["descriptors"], axis=1)
        np.testing.assert_allclose(norms, 1.0, atol=1e-4)
        self.assertTrue((f["keypoints"][:, 0] >= 0).all() and (f["keypoints"][:, 0] <= 319).all())

    def test_extract_equals_the_cli_bit_for_bit(self):
        with tempfile.TemporaryDirectory() as d:
            img_path = os.path.join(d, "img.ppm")
            write_ppm(img_path, self.image)
            out = os.path.join(d, "features.h5")
            subprocess.run([os.environ["TRAQPOINT_BIN"], "extract", img_path, "--output", out,
                            "--max-keypoints", "512", "--threads", "1", "--quiet"], check=True)
            cli = traqpoint.read_features(out, "img.ppm")
            py = self.extractor.extract(traqpoint.read_image(img_path))
            for key in ("keypoints", "scores", "descriptors"):
                self.assertEqual(cli[key].shape, py[key].shape, key)
                self.assertEqual(np.abs(cli[key] - py[key]).max(), 0.0, key)

    def test_rgb_and_bgr_orders_give_the_same_features(self):
        rgb = self.extractor.extract(self.image)
        bgr = self.extractor.extract(np.ascontiguousarray(self.image[:, :, ::-1]), color="bgr")
        np.testing.assert_array_equal(rgb["keypoints"], bgr["keypoints"])

    def test_gray_and_strided_inputs(self):
        gray = np.ascontiguousarray(self.image[:, :, 0])
        self.assertGreater(self.extractor.extract(gray)["keypoints"].shape[0], 100)
        # A non-contiguous view (every other column) is accepted and copied.
        view = self.image[:, ::2, :]
        f = self.extractor.extract(view)
        self.assertEqual(f["image_size"], (160, 240))

    def test_bad_images_raise_with_a_clear_message(self):
        with self.assertRaisesRegex(ValueError, "uint8"):
            self.extractor.extract(self.image.astype(np.float32))
        with self.assertRaisesRegex(ValueError, "HxWx3"):
            self.extractor.extract(np.zeros((10, 10, 2), np.uint8))
        with self.assertRaisesRegex(ValueError, "empty"):
            self.extractor.extract(np.zeros((0, 10, 3), np.uint8))
        with self.assertRaisesRegex(ValueError, "color"):
            self.extractor.extract(self.image, color="hsv")

    def test_bad_files_raise_naming_the_file(self):
        with self.assertRaisesRegex(RuntimeError, "no_such_model.tqp"):
            traqpoint.Extractor(model="/nonexistent/no_such_model.tqp")
        with self.assertRaisesRegex(RuntimeError, "missing.png"):
            traqpoint.read_image("/nonexistent/missing.png")
        with self.assertRaises(traqpoint.Error):
            traqpoint.Extractor(max_keypoints=0)

    def test_baselines_too(self):
        sift = traqpoint.Extractor(model="sift", max_keypoints=300)
        f = sift.extract(self.image)
        self.assertEqual(f["descriptors"].shape[1], 128)
        orb = traqpoint.Extractor(model="orb", max_keypoints=300).extract(self.image)
        self.assertEqual(orb["descriptors"].dtype, np.uint8)


class MatchTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        """A textured image and the same view shifted: its content moves by (-7, -5)."""
        traqpoint.set_num_threads(1)
        big = textured_image(h=250, w=330, seed=3)
        cls.img = np.ascontiguousarray(big[0:240, 0:320])
        cls.shifted = np.ascontiguousarray(big[5:245, 7:327])
        cls.ex = traqpoint.Extractor(max_keypoints=512)
        cls.f0, cls.f1 = cls.ex.extract(cls.img), cls.ex.extract(cls.shifted)

    def test_a_shifted_image_matches_with_the_shift(self):
        f0, f1 = self.f0, self.f1
        m = traqpoint.match(f0, f1)
        self.assertEqual(m["matches0"].dtype, np.int32)
        self.assertEqual(m["matches0"].shape, (f0["keypoints"].shape[0],))
        ok = m["matches0"] >= 0
        self.assertGreater(ok.sum(), 50)
        d = f1["keypoints"][m["matches0"][ok]] - f0["keypoints"][ok]
        np.testing.assert_allclose(np.median(d, axis=0), [-7, -5], atol=1.0)
        # Arrays work as well as dicts, and every matcher is reachable.
        m2 = traqpoint.match(f0["descriptors"], f1["descriptors"], method="mnn")
        self.assertGreater((m2["matches0"] >= 0).sum(), 50)
        with self.assertRaises(traqpoint.Error):
            traqpoint.match(f0, f1, method="magic")

    def test_refine_moves_matches_towards_the_shift_and_needs_a_dense_model(self):
        ex, img, shifted, f0, f1 = self.ex, self.img, self.shifted, self.f0, self.f1
        m = traqpoint.match(f0, f1)
        ok = m["matches0"] >= 0
        k1 = ex.refine(f0, f1, m, shifted, radius=3)
        self.assertEqual(k1.shape, f1["keypoints"].shape)
        self.assertEqual(k1.dtype, np.float32)
        matched = np.zeros(len(k1), bool)
        matched[m["matches0"][ok]] = True
        np.testing.assert_array_equal(k1[~matched], f1["keypoints"][~matched])
        moved = np.abs(k1 - f1["keypoints"]).max(axis=1)
        self.assertLessEqual(moved.max(), 3.5)
        # Each refined point is where the second image's dense descriptor is most like its
        # match's: more similar than at the detected point (a detector that already places
        # points within 1 px need not gain in position from it; the shipped one since
        # session 23 does not).
        idx = m["matches0"][ok]
        def similarity(k):
            return (ex.describe_at(shifted, k[idx]) * f0["descriptors"][ok]).sum(axis=1)
        refined, detected = similarity(k1), similarity(f1["keypoints"])
        self.assertGreater(refined.mean(), detected.mean())
        self.assertGreaterEqual((refined >= detected - 1e-3).mean(), 0.95)
        # describe_at at the extracted keypoints gives the extracted descriptors.
        d = ex.describe_at(img, f0["keypoints"][:20])
        np.testing.assert_allclose(d, f0["descriptors"][:20], atol=1e-5)
        sift = traqpoint.Extractor(model="sift")
        s0, s1 = sift.extract(img), sift.extract(shifted)
        with self.assertRaisesRegex(traqpoint.Error, "refine-radius"):
            sift.refine(s0, s1, traqpoint.match(s0, s1, method="ratio"), shifted)
        with self.assertRaisesRegex(traqpoint.Error, "--refine-radius must be >= 0"):
            ex.refine(f0, f1, m, shifted, radius=-1)

    def test_refine_flow_moves_sift_matches_onto_the_shift(self):
        # SIFT's keypoints on the shifted view, each moved 2 px off: Lucas-Kanade from image 0
        # brings the matched ones back onto the true shift (-7, -5), the others stay.
        img, shifted = self.img, self.shifted
        sift = traqpoint.Extractor(model="sift")
        s0, s1 = sift.extract(img), sift.extract(shifted)
        m = traqpoint.match(s0, s1, method="ratio")
        ok = m["matches0"] >= 0
        self.assertGreater(ok.sum(), 20)
        true = s0["keypoints"][ok] + np.float32([-7, -5])
        correct = np.abs(s1["keypoints"][m["matches0"][ok]] - true).max(axis=1) < 0.5
        self.assertGreater(correct.sum(), 10)
        off = dict(s1)
        off["keypoints"] = s1["keypoints"] + np.float32([2, -1.5])
        k1 = sift.refine_flow(s0, off, m, img, shifted, window=15)
        self.assertEqual(k1.shape, s1["keypoints"].shape)
        idx = m["matches0"][ok][correct]
        err = np.abs(k1[idx] - true[correct]).max(axis=1)
        self.assertLess(np.median(err), 0.2)
        matched = np.zeros(len(k1), bool)
        matched[m["matches0"][ok]] = True
        np.testing.assert_array_equal(k1[~matched], off["keypoints"][~matched])
        with self.assertRaisesRegex(traqpoint.Error, "--flow-window must be 0"):
            sift.refine_flow(s0, off, m, img, shifted, window=16)

    def test_subpixel_parabola_refines_the_same_peaks(self):
        img = np.ascontiguousarray(self.img[:224])  # 320x224: multiples of 32, no resize
        soft = traqpoint.Extractor(model="auto", max_keypoints=300)
        par = traqpoint.Extractor(model="auto", max_keypoints=300, subpixel="parabola")
        fs, fp = soft.extract(img), par.extract(img)
        kp = fp["keypoints"]
        self.assertEqual(len(kp), len(fs["keypoints"]))
        self.assertLessEqual(np.abs(kp - np.round(kp)).max(), 0.5 + 1e-4)
        # Each point lies within the reference's 5x5 soft-argmax window of one of its points.
        d = np.linalg.norm(kp[:, None, :] - fs["keypoints"][None, :, :], axis=2).min(axis=1)
        self.assertLessEqual(d.max(), 2.5 * np.sqrt(2))
        self.assertGreater(d.max(), 0.05)
        with self.assertRaisesRegex(traqpoint.Error, "--subpixel"):
            traqpoint.Extractor(model="auto", subpixel="cubic")

    def test_nms_radius_spreads_the_keypoints(self):
        img = np.ascontiguousarray(self.img[:224])
        near = traqpoint.Extractor(model="auto", subpixel="parabola").extract(img)
        far = traqpoint.Extractor(model="auto", subpixel="parabola", nms_radius=5).extract(img)
        def min_gap(kp):  # smallest Chebyshev distance between two keypoints
            d = np.abs(kp[:, None, :] - kp[None, :, :]).max(axis=2)
            return (d + np.eye(len(kp)) * 1e9).min()
        self.assertLess(len(far["keypoints"]), len(near["keypoints"]))
        self.assertGreater(min_gap(far["keypoints"]), 4.0)
        self.assertLess(min_gap(near["keypoints"]), 4.0)
        with self.assertRaisesRegex(traqpoint.Error, "--nms-radius"):
            traqpoint.Extractor(model="auto", nms_radius=0)


if __name__ == "__main__":
    unittest.main()

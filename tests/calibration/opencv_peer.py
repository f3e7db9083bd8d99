#!/usr/bin/env python3
"""The peer of `ripley calibrate`: OpenCV's own stereo calibration, as its stereo_calib
sample does it, on every pair of two folders (paired by name without "left"/"right").
Prints one JSON object: each eye's fx, fy, cx, cy, distortion and RMS, the pair's R, T
and RMS. Units of T: those of --square."""
import argparse
import glob
import json
import os
import re

import cv2
import numpy as np


def key(path):
    stem = os.path.splitext(os.path.basename(path))[0].lower()
    return re.sub("left|right", "", stem)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--left", required=True)
    ap.add_argument("--right", required=True)
    ap.add_argument("--columns", type=int, default=9)
    ap.add_argument("--rows", type=int, default=6)
    ap.add_argument("--square", type=float, default=1.0)
    a = ap.parse_args()
    pattern = (a.columns, a.rows)
    left = {key(p): p for p in glob.glob(os.path.join(a.left, "*"))}
    right = {key(p): p for p in glob.glob(os.path.join(a.right, "*"))}
    board = np.zeros((a.columns * a.rows, 3), np.float32)
    board[:, :2] = np.mgrid[0 : a.columns, 0 : a.rows].T.reshape(-1, 2) * a.square
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    objects, corners_l, corners_r, size, used = [], [], [], None, []
    for k in sorted(left):
        if k not in right:
            continue
        found = []
        for path in (left[k], right[k]):
            image = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
            if image is None:
                break
            ok, corners = cv2.findChessboardCorners(
                image, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
            )
            if not ok:
                break
            corners = cv2.cornerSubPix(image, corners, (11, 11), (-1, -1), criteria)
            found.append(corners)
            size = image.shape[::-1]
        if len(found) == 2:
            objects.append(board)
            corners_l.append(found[0])
            corners_r.append(found[1])
            used.append(k)
    rms_l, k_l, d_l, _, _ = cv2.calibrateCamera(objects, corners_l, size, None, None)
    rms_r, k_r, d_r, _, _ = cv2.calibrateCamera(objects, corners_r, size, None, None)
    rms, _, _, _, _, rotation, translation, _, _ = cv2.stereoCalibrate(
        objects, corners_l, corners_r, k_l, d_l, k_r, d_r, size,
        flags=cv2.CALIB_FIX_INTRINSIC,
        criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 30, 1e-6),
    )

    def eye(k, d, r):
        return {"fx": k[0, 0], "fy": k[1, 1], "cx": k[0, 2], "cy": k[1, 2],
                "distortion": d.ravel().tolist(), "rms_px": r}

    print(json.dumps({
        "pairs": len(used),
        "left": eye(k_l, d_l, rms_l),
        "right": eye(k_r, d_r, rms_r),
        "rotation": rotation.tolist(),
        "translation": translation.ravel().tolist(),
        "rms_px": rms,
        "opencv": cv2.__version__,
    }))


if __name__ == "__main__":
    main()

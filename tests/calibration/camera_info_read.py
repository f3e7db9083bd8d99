#!/usr/bin/env python3
"""Reads a camera_info YAML file as ROS does (camera_calibration_parsers /
camera_info_manager: yaml.safe_load, then each matrix's rows, cols and data) and prints
it as one JSON object: width, height, name, distortion model, K, D, R and P, each
matrix as a flat row-major list. Exits non-zero, naming the key, when the file is not
one ROS would load."""
import json
import sys

import yaml

MATRICES = {
    "camera_matrix": (3, 3),
    "rectification_matrix": (3, 3),
    "projection_matrix": (3, 4),
}


def matrix(info, key, shape):
    m = info[key]
    rows, cols = m["rows"], m["cols"]
    data = [float(v) for v in m["data"]]
    if shape is not None and (rows, cols) != shape:
        sys.exit(f"{key}: {rows}x{cols}, ROS wants {shape[0]}x{shape[1]}")
    if rows * cols != len(data):
        sys.exit(f"{key}: {rows}x{cols} but {len(data)} values")
    return data


def main():
    with open(sys.argv[1]) as f:
        info = yaml.safe_load(f)
    out = {
        "width": int(info["image_width"]),
        "height": int(info["image_height"]),
        "name": str(info["camera_name"]),
        "model": str(info["distortion_model"]),
        "K": matrix(info, "camera_matrix", MATRICES["camera_matrix"]),
        "D": matrix(info, "distortion_coefficients", None),
        "R": matrix(info, "rectification_matrix", MATRICES["rectification_matrix"]),
        "P": matrix(info, "projection_matrix", MATRICES["projection_matrix"]),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()

#!/usr/bin/env bash
# Side-by-side segmenter benchmark on one set of frames and one decision table:
#   1. the OpenCV/numpy peer (shared/tools/peer_opencv_segmenter.py), which also builds
#      the decision table from the scene's histograms and dumps it (--dump-lut),
#      and checks itself against its slow reference (--verify);
#   2. the tuned C floor (shared/tools/floor_read.c, gcc -O3 -march=native), whose
#      `lut+block` figure is the compiled reference for lookup + block vote;
#   3. `ripley segment` (release build) with the very table the peer dumped.
# Each prints the median ms per frame over all timed frames (one thread, decoding
# excluded, frames held in memory). The rounds alternate the three tools so that
# the shared machine's load hits them alike; the figures of every round are printed,
# then the medians over rounds and the two ratios the segmenter is held to:
#   peer / ripley   (goal >= 3)      ripley / C lut+block   (goal <= 1.5)
#
# Environment:
#   RIPLEY_TOOLS  the shared tools (default ../shared/tools from the repository root)
#   COUNT         frames to render (default 100: ~100 MB, more than L3, as the peer's own runs)
#   ROUNDS        rounds of the three tools (default 3)
#   SCENE         an existing make_scene_frames.py output to reuse (skips rendering)
#   WORK          where to write (default: a new temp dir)
# Needs python3 with numpy and OpenCV (pip install numpy opencv-python-headless) and gcc.
set -euo pipefail

repo_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo_root"
tools=${RIPLEY_TOOLS:-../shared/tools}
count=${COUNT:-100}
rounds=${ROUNDS:-3}
work=${WORK:-$(mktemp -d -t ripley-bench-XXXXXX)}
mkdir -p "$work"

if ! python3 -c 'import numpy, cv2' 2>/dev/null; then
    echo "error: python3 with numpy and OpenCV is needed: pip install numpy opencv-python-headless" >&2
    exit 1
fi
command -v gcc >/dev/null || { echo "error: gcc is needed for the C floor" >&2; exit 1; }

scene=${SCENE:-$work/scene}
if [[ -z "${SCENE:-}" ]]; then
    echo "== rendering $count frames into $scene"
    python3 "$tools/make_scene_frames.py" --out "$scene" --count "$count" --ppm >"$work/render.log"
    tail -n 1 "$work/render.log"
fi
[[ -d "$scene/frames_ppm" ]] || { echo "error: $scene has no frames_ppm/ (render with --ppm)" >&2; exit 1; }

echo "== building the C floor and ripley (release)"
gcc -O3 -march=native -o "$work/floor_read" "$tools/floor_read.c"
cargo build --release --quiet --bin ripley
target_dir=${CARGO_TARGET_DIR:-$repo_root/target}
ripley="$target_dir/release/ripley"

value_of() { grep -o "^$1=[0-9.]*" | tail -n 1 | cut -d= -f2; }

peer_ms=() c_ms=() ours_ms=()
for round in $(seq 1 "$rounds"); do
    # The peer's numpy needs no BLAS; OPENBLAS_* would only slow it (docs/BENCHMARKS.md).
    verify=()
    [[ $round == 1 ]] && verify=(--verify)
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python3 "$tools/peer_opencv_segmenter.py" \
        --frames "$scene/frames" --fg-hist "$scene/fg_hist.u32" --bg-hist "$scene/bg_hist.u32" \
        --out "$work/peer.json" --dump-lut "$work/lut.bin" --repeat 3 "${verify[@]}" >"$work/peer.log"
    if [[ $round == 1 ]]; then
        grep '^verify:' "$work/peer.log"
        grep -q '^verify: OK' "$work/peer.log" || { echo "error: the peer failed its own check" >&2; exit 1; }
    fi
    "$work/floor_read" --lut "$work/lut.bin" --repeat 3 "$scene"/frames_ppm/*.ppm >"$work/floor.log"
    "$ripley" segment --model "$work/lut.bin" --frames "$scene/frames" --out "$work/ripley.json" \
        --repeat 3 >"$work/ripley.log"
    peer_ms+=("$(value_of opencv_ms_per_frame <"$work/peer.log")")
    c_ms+=("$(value_of c_lut_block_ms <"$work/floor.log")")
    ours_ms+=("$(value_of ms_per_frame <"$work/ripley.log")")
    printf 'round %d: peer %s ms  C lut+block %s ms  ripley %s ms\n' \
        "$round" "${peer_ms[-1]}" "${c_ms[-1]}" "${ours_ms[-1]}"
done

echo "== agreement (same table, same frames)"
python3 - "$work/peer.json" "$work/ripley.json" <<'PY'
import json, sys
peer, ours = (json.load(open(p))["frames"] for p in sys.argv[1:3])
assert [f["frame"] for f in peer] == [f["frame"] for f in ours], "frame lists differ"
n_peer = sum(len(f["regions"]) for f in peer)
n_ours = sum(len(f["regions"]) for f in ours)
same = all(
    len(a["regions"]) == len(b["regions"])
    and all(x["area_px"] == y["area_px"] and x["bbox"] == y["bbox"]
            and abs(x["centroid"][0] - y["centroid"][0]) < 1e-3
            and abs(x["centroid"][1] - y["centroid"][1]) < 1e-3
            for x, y in zip(a["regions"], b["regions"]))
    for a, b in zip(peer, ours))
print("regions: peer %d, ripley %d; region by region: %s" % (n_peer, n_ours, "same" if same else "DIFFERENT"))
sys.exit(0 if same else 1)
PY

median() { printf '%s\n' "$@" | sort -g | awk '{v[NR]=$1} END {print (NR % 2) ? v[(NR+1)/2] : (v[NR/2]+v[NR/2+1])/2}'; }
peer=$(median "${peer_ms[@]}")
c=$(median "${c_ms[@]}")
ours=$(median "${ours_ms[@]}")
echo "== $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//'), $(nproc) cores, $(head -n 1 "$work/floor.log" | cut -d' ' -f1-2)"
echo "peer_opencv_ms_per_frame=$peer"
echo "c_lut_block_ms=$c"
echo "ripley_ms_per_frame=$ours"
awk -v p="$peer" -v c="$c" -v r="$ours" 'BEGIN {
    printf "speedup_vs_peer=%.2f (goal >= 3)\n", p / r
    printf "ratio_vs_c_lut_block=%.2f (goal <= 1.5)\n", r / c
}'

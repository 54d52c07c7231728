#!/usr/bin/env bash
# Fetches the BlazePose models deixis's pose stage runs from the
# PyPI wheel of mediapipe 0.10.14 (Apache-2.0), pinned by version and
# checksum, into models/ (not committed). Needs python3 with pip; downloads
# ~36 MB once. Nothing else in deixis downloads anything.
#
#   scripts/fetch-models.sh            # into ./models
#   scripts/fetch-models.sh DIR        # into DIR
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-models}"
wheel="mediapipe-0.10.14-cp311-cp311-manylinux_2_17_x86_64.manylinux2014_x86_64.whl"
wheel_sha="a807328339e7356fda0bb14df12fedbf1d33bdf81649c5f8666b0026b1cc30b4"
declare -A files=(
  [mediapipe/modules/pose_detection/pose_detection.tflite]=9ba9dd3d42efaaba86b4ff0122b06f29c4122e756b329d89dca1e297fd8f866c
  [mediapipe/modules/pose_landmark/pose_landmark_full.tflite]=e9a5c5cb17f736fafd4c2ec1da3b3d331d6edbe8a0d32395855aeb2cdfd64b9f
)
mkdir -p "$out"
have_all=1
for f in "${!files[@]}"; do
  t="$out/$(basename "$f")"
  if [ ! -f "$t" ] || [ "$(sha256sum "$t" | cut -d' ' -f1)" != "${files[$f]}" ]; then have_all=0; fi
done
if [ "$have_all" = 1 ]; then echo "models already in $out"; exit 0; fi
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
python3 -m pip download "mediapipe==0.10.14" --no-deps --only-binary=:all: \
  --platform manylinux2014_x86_64 --python-version 311 -d "$tmp" -q
[ "$(sha256sum "$tmp/$wheel" | cut -d' ' -f1)" = "$wheel_sha" ] || { echo "checksum mismatch for $wheel" >&2; exit 1; }
for f in "${!files[@]}"; do
  python3 - "$tmp/$wheel" "$f" "$out" <<'PY'
import os, sys, zipfile
wheel, member, out = sys.argv[1:]
with zipfile.ZipFile(wheel) as z, open(os.path.join(out, os.path.basename(member)), "wb") as f:
    f.write(z.read(member))
PY
  t="$out/$(basename "$f")"
  [ "$(sha256sum "$t" | cut -d' ' -f1)" = "${files[$f]}" ] || { echo "checksum mismatch for $t" >&2; exit 1; }
  echo "fetched $t"
done

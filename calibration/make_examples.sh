#!/bin/sh
# Regenerate the default profiles of calibration/ and the example calibration recordings in
# calibration/examples/ (simulated with `coupled-ik simulate`, small CSVs of a few hundred rows).
# Run from anywhere: ./calibration/make_examples.sh   (uses .venv/bin if it exists).
# tests/test_calibrate.py checks that the defaults are current and that every example
# calibrates and recovers its truth.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
bin="$root/.venv/bin"
[ -x "$bin/coupled-ik" ] || bin=$(dirname "$(command -v coupled-ik)")
cik="$bin/coupled-ik"
ex="$here/examples"
mkdir -p "$ex"

# defaults (alignment_right/left.yaml, regression_default.yaml) and the example truths
# (examples/true_alignment.yaml, examples/true_hand.yaml)
"$bin/python" -m coupled_ik.calibration.defaults "$here"
chmod 644 "$here"/*.yaml "$ex"/*.yaml

# sensors: the glove's F and T joints held in six molds, raw counts through the emulator map
"$cik" simulate --motion molds --sensors "$here/emulator_sensors.yaml" --noise-deg 0.1 \
    --rate 25 --seed 1 -o "$ex/molds.csv"
# alignment: six known postures held 1 s, glove strapped on at examples/true_alignment.yaml
"$cik" simulate --motion poses --alignment "$ex/true_alignment.yaml" --noise-deg 0.2 \
    --rate 25 --seed 2 -o "$ex/poses.csv"
# hand size: flat, 8 s of free finger motion, flat; the hand of examples/true_hand.yaml
"$cik" simulate --motion sizing --hand "$ex/true_hand.yaml" --duration 8 --noise-deg 0.2 \
    --rate 25 --seed 3 -o "$ex/sizing.csv"
# regression: flat hand and fist, held
"$cik" simulate --motion flat --noise-deg 0.1 --rate 25 --seed 4 -o "$ex/flat.csv"
"$cik" simulate --motion fist --noise-deg 0.1 --rate 25 --seed 5 -o "$ex/fist.csv"

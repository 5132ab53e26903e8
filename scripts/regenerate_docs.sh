#!/usr/bin/env bash
# Regenerate the committed reproduction: docs/reproduction.md, its figures in
# docs/reproduction/ (the README shows docs/reproduction/q1_noise.png), and the CI
# reference docs/reproduction-reduced.json that tests/test_reproduce.py compares the
# code's reduced-size numbers with. Run from a clean checkout of the commit to be
# recorded (the report states it); extra arguments go to the full run, e.g.
# `--device cuda`. The reduced reference is made on the CPU, as CI runs it.
set -euo pipefail
cd "$(dirname "$0")/.."
PISTONNES="${PISTONNES:-.venv/bin/pistonnes}"
WORK=results/regenerate
rm -rf "$WORK"  # fresh studies: a complete folder of the same config would be reused, whatever the code
# the reduced run first: both state the commit, and the full run rewrites tracked files in docs/
"$PISTONNES" reproduce --reduced --device cpu --out "$WORK/reduced" --work "$WORK/reduced" --quiet
"$PISTONNES" reproduce --out docs --work "$WORK/full" "$@"
cp "$WORK/reduced/reproduction.json" docs/reproduction-reduced.json
rm docs/reproduction.json  # the full record stays out of docs/: the reduced one is the reference
echo "regenerated docs/reproduction.md, docs/reproduction/ and docs/reproduction-reduced.json"

#!/usr/bin/env bash
# Re-runs the commands whose outputs lie in results/ (with the shipped weights of www/models/),
# in the order they depend on each other: the detectors are tuned before Table I scores them.
#
#   bash scripts/results.sh                 # every step (about 50 minutes on a 2-core CPU)
#   bash scripts/results.sh table1 real     # only some: baselines table1 realism real
#                                           # robustness mapping towns training
#
# Each step writes where results/README.md says its files come from; the figures in README.md
# and MODEL.md are read from those files by hand, so check them after a run.
set -euo pipefail
cd "$(dirname "$0")/.."

# RADAR_ISM_BIN names a `radar-ism` already built from this tree (e.g. while another cargo
# holds the build directory's lock), with `radar-ism-lab` beside it (or RADAR_ISM_LAB_BIN);
# otherwise both release binaries are built first (cli/ and lab/).
if [ -n "${RADAR_ISM_BIN:-}" ]; then
    bin="$RADAR_ISM_BIN"
    lab="${RADAR_ISM_LAB_BIN:-$(dirname "$bin")/radar-ism-lab}"
else
    export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/cache/radar-ism/target}"
    cargo build --release --quiet -p radar-ism-cli -p radar-ism-lab
    bin="$CARGO_TARGET_DIR/release/radar-ism"
    lab="$CARGO_TARGET_DIR/release/radar-ism-lab"
fi
samples=www/samples/oxford-radar-robotcar

steps=("$@")
if [ ${#steps[@]} -eq 0 ]; then
    steps=(baselines table1 realism real robustness mapping towns training)
fi

step() {
    echo "== $1 ($(date -u +%H:%M:%S) UTC)"
}

for s in "${steps[@]}"; do
    case "$s" in
    baselines)
        step "tune the classical detectors on the training split"
        "$lab" tune-baselines --count 48 --seed 0 --out results/tuned-baselines.json
        cp results/tuned-baselines.json www/models/baselines.json
        ;;
    table1)
        methods=cfar-1d-polar,cfar-2d-cartesian,static-threshold,os-cfar-1d,deep-ism
        step "Table I on 200 test frames"
        "$bin" eval --split test --count 200 --methods "$methods" \
            --json results/table1-test-200.json --png results/figures | tee results/table1-test-200.md
        step "Table I on 200 frames of the held-out organic towns"
        "$bin" eval --split ood --count 200 --methods "$methods" \
            --json results/table1-ood-200.json | tee results/table1-ood-200.md
        # Four times the drives, for intervals a quarter as wide as the 200 frames' (5 drives).
        step "Table I on 800 test frames and 800 organic-town frames (20 drives each)"
        "$bin" eval --split test --count 800 --methods "$methods" \
            --json results/table1-test-800.json | tee results/table1-test-800.md
        "$bin" eval --split ood --count 800 --methods "$methods" \
            --json results/table1-ood-800.json | tee results/table1-ood-800.md
        ;;
    realism)
        step "real scans against simulated ones"
        "$lab" realism --real "$samples" --sim-count 40 --out results/realism
        ;;
    real)
        step "label-free checks on the real scans"
        "$lab" real-eval --real "$samples" --models deep-ism,deep-ism:fast-v1 --sim-count 24 \
            --out results/real
        ;;
    robustness)
        step "nuisances real scans show"
        "$lab" robustness --split validation --count 48 --models deep-ism,deep-ism:fast-v1 \
            --out results/robustness
        ;;
    mapping)
        step "maps of 20 whole test drives"
        "$lab" map-eval --split test --drives 20 --frames 40 --model deep-ism --gamma-max 0.8,0.9 --hit-p 0.65 --unclamped --decay 0.05 --pose-noise 0.01,1,0.2,0.5 \
            --out results/mapping
        cp results/mapping/beam-model.json www/models/beam-model.json
        step "the model for maps on 20 test and 20 ood drives, with the line-of-sight ceiling"
        for split in test ood; do
            out=results/mapping/deep-ism-map
            [ "$split" = ood ] && out=results/mapping/deep-ism-map-ood
            "$lab" map-eval --split "$split" --seed 0 --drives 20 --frames 40 --tune-drives 4 --cell 0.3 \
                --model deep-ism:map --gamma-max 0.9 --hit-p 0.55 --occlusion-p 0.75 --label-rule map \
                --line-of-sight --resamples 1000 --out "$out"
        done
        step "the real scans fused with their odometry"
        tmp=$(mktemp -d)
        trap 'rm -rf "$tmp"' EXIT
        "$bin" map "$samples" --poses "$samples/radar_odometry.csv" --out "$tmp/map"
        cp "$tmp/map/map.png" results/mapping/oxford-map.png
        cp "$tmp/map/map.yaml" results/mapping/oxford-map.yaml
        "$bin" map "$samples" --poses "$samples/radar_odometry.csv" --gamma-max 0.9 \
            --out "$tmp/map-gamma"
        cp "$tmp/map-gamma/map.png" results/mapping/oxford-map-gamma0.9.png
        ;;
    towns)
        step "plans of two test towns"
        "$lab" town --split test --drive 1 --out results/figures/town-test-1.png
        "$lab" town --split test --drive 3 --out results/figures/town-test-3.png
        ;;
    training)
        step "the shipped model's training curves"
        csvs=()
        for f in www/models/fast-stage*.metrics.csv www/models/fast.metrics.csv; do
            csvs+=("$f")
        done
        "$lab" plot-training "${csvs[@]}" --out results/figures/training-fast.png
        ;;
    *)
        echo "unknown step '$s' (baselines table1 realism real robustness mapping towns training)" >&2
        exit 2
        ;;
    esac
done
echo "== done ($(date -u +%H:%M:%S) UTC)"

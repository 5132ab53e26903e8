#!/bin/bash
# One GPU session's measurements, run on the lent machine after warp is unpacked (see
# README, "Benchmarks"): WHAT is one of
#   variants  kernel tunings and launch plans ($VARIANTS) at batch sizes $SIZES (first: 262144)
#             and tolerance $TOL (the solver's), the previous kernel (.baseline, when carried)
#             and one repeated design; the fastest float64 tuning at the first size goes to
#             $HOME/best_tuning.txt, which the later modes run unless PISTONNES_TUNING is set
#   tol1pc    the 1 %-tolerance rows (the reference): one launch a cycle, and the best
#   ncu       Nsight Compute's sections for one launch of the kernel ($PISTONNES_TUNING)
#   bench     the integrator benchmark at 1 to 1M designs, float64 and float32
#   conveyor  whole engine cycles at 262,144 and 1,048,576 designs, every step counted: the
#             default launch (the conveyor, 2 waves in flight) beside every design in flight
#             at once (in_flight=0, the launch before it), 1 and 4 waves, and the previous
#             tree's (.baseline, when carried) kernel and engine-cycle rates, same call
#   scans     the 1M-design scan, the paper sweep and configs/scan.toml, end to end
#   peers     the JAX peer on the same GPU
#   memory    host memory of a 10M-design scan
#   tests     the test suite (CUDA tests included)
#   reproduce pistonnes reproduce --device cuda
#   ray       the Ray executor (one GPU actor) against the local one, 1,048,576 designs end to end
#             (needs the ray extra and root for its network namespace; RAY_NETNS=0 runs without)
# Logs go under $OUT; the Warp kernel cache is .kcache (benchmarks/precompile_cuda.py).
set -u
export WARP_CACHE_PATH=$PWD/.kcache PYTHONUNBUFFERED=1 PYTHONPATH=${PYTHONPATH:-}:$PWD
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
quiet() { grep -v "^Warp\|^ *CUDA Toolkit\|^ *Devices\|^ *\"\|^ *Kernel cache\|^   */"; }
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv,noheader | tee "$OUT/gpu.txt"
for what in "$@"; do
  case $what in
    variants)
      base=(); [ -d .baseline ] && base=(--baseline .baseline --baseline-label "${BASELINE_LABEL:-previous kernel}")
      timeout 240 python benchmarks/gpu_variants.py --precisions float64 --n "${SIZES:-262144}" ${TOL:+--tol $TOL} --identical "${base[@]}" \
        --best "$HOME/best_tuning.txt" --variants "${VARIANTS:-}" 2>&1 | quiet | tee "$OUT/variants.txt" | tail -20
      export PISTONNES_TUNING=${PISTONNES_TUNING-$(cat "$HOME/best_tuning.txt")}; echo "tuning from here on: '$PISTONNES_TUNING'" ;;
    tol1pc)
      timeout 90 python benchmarks/gpu_variants.py --precisions float64 --n 262144,1048576 --tol 1e-2 \
        --variants "slices=1,streams=1;${PISTONNES_TUNING:-}" 2>&1 | quiet | tail -7 | tee "$OUT/tol1pc.txt" ;;
    ncu)
      timeout 200 ncu --clock-control none -k regex:integrate --launch-count 1 --section SpeedOfLight --section Occupancy --section LaunchStats \
        --section WarpStateStats --section SchedulerStats --section ComputeWorkloadAnalysis --section InstructionStats --section MemoryWorkloadAnalysis \
        python benchmarks/one_launch.py 262144 2000 "${PISTONNES_TUNING:-$(cat $HOME/best_tuning.txt 2>/dev/null)}" > "$OUT/ncu.txt" 2>&1; grep -E "Throughput|Occupancy|Warp Cycles|Issued|Eligible|Registers|L1/TEX Hit|Executed Ipc|No Eligible|Stall" "$OUT/ncu.txt" | head -40 ;;
    bench)
      timeout 150 python benchmarks/integrator.py --device cuda --sizes 1,1024,65536,262144,1048576 --precisions float64,float32 --steps 20000 2>&1 | quiet | tail -14 | tee "$OUT/integrator.txt" ;;
    conveyor)
      wave=$(python -c "import warp as wp; wp.init(); print(wp.get_device('cuda:0').sm_count * 6 * 64)")
      if [ -d .baseline ]; then
        (cd .baseline && PYTHONPATH=$PWD timeout 200 python benchmarks/integrator.py --device cuda --sizes 262144,1048576 --precisions float64 \
          --engine-cycles --steps 20000 --repeats 2) 2>&1 | quiet | grep "^|" | sed 's/^| pistonnes/| previous tree/' | tee "$OUT/conveyor.txt"
      fi
      timeout 300 python benchmarks/integrator.py --device cuda --sizes 262144,1048576 --precisions float64 --engine-cycles \
        --engine-tunings "in_flight=0;in_flight=$wave;in_flight=$((4 * wave))" --steps 20000 --repeats 2 2>&1 | quiet | grep "^|" | tee -a "$OUT/conveyor.txt" ;;
    scans)
      for c in benchmarks/configs/scan_1m.toml configs/paper.toml configs/scan.toml; do
        timeout 120 python -m pistonnes sweep $c --out /tmp/sw_$(basename $c .toml) --device cuda 2>&1 | quiet | tee -a "$OUT/sweeps.txt"
      done
      du -sh /tmp/sw_*/designs | tee -a "$OUT/sweeps.txt" ;;
    peers)
      timeout 240 python benchmarks/integrator.py --device cuda --sizes 65536,262144 --steps 5000 --peers jax --jax-device cuda:0 2>&1 | quiet | tail -14 | tee "$OUT/peers_gpu.txt" ;;
    memory)
      timeout 200 python benchmarks/memory_scan.py --designs 1000000,10000000 --chunks 262144 --device cuda 2>&1 | quiet | tail -8 | tee "$OUT/memory.txt" ;;
    tests)
      timeout 400 python -m pytest -q -x -p no:cacheprovider --deselect tests/test_reliability.py::test_kill_and_resume_at_random_moments_reduced 2>&1 | tail -5 | tee "$OUT/tests.txt" ;;
    ray)
      timeout 580 python benchmarks/ray_executor.py --device cuda --repeats 3 $([ "${RAY_NETNS:-1}" = 0 ] && echo --no-netns) 2>&1 | quiet | tail -12 | tee "$OUT/ray_executor.txt" ;;
    reproduce)
      ( time timeout 400 python -m pistonnes reproduce --device cuda --out /tmp/rep --work /tmp/repwork ) 2>&1 | quiet | tail -25 | tee "$OUT/reproduce.txt"
      mkdir -p "$OUT/rep" && cp /tmp/rep/reproduction.md "$OUT/rep/" 2>/dev/null ;;
  esac
done

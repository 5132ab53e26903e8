#!/bin/bash
# GPU session, part A: kernel variants, the integrator benchmark, the 1M scan and the paper
# sweep; part B: the JAX peer and the 10M-design memory scan. Logs under $OUT.
set -u
export WARP_CACHE_PATH=$PWD/.kcache PYTHONUNBUFFERED=1 PYTHONPATH=${PYTHONPATH:-}:$PWD
OUT=${OUT:-/tmp/out}; mkdir -p "$OUT"
quiet() { grep -v "^Warp\|^ *CUDA Toolkit\|^ *Devices\|^ *\"\|^ *Kernel cache\|^   */"; }
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv,noheader | tee "$OUT/gpu.txt"
if [[ $1 == A ]]; then
  timeout 150 python benchmarks/gpu_variants.py --caps none,168,128 --precisions float64,float32 --identical --baseline .baseline 2>&1 | quiet | tail -12 | tee "$OUT/variants.txt"
  timeout 150 python benchmarks/integrator.py --device cuda --sizes 1,1024,65536,262144,1048576 --precisions float64,float32 --steps 20000 2>&1 | quiet | tail -14 | tee "$OUT/integrator.txt"
  for c in benchmarks/configs/scan_1m.toml configs/paper.toml configs/scan.toml; do
    timeout 120 python -m pistonnes sweep $c --out /tmp/sw_$(basename $c .toml) --device cuda 2>&1 | quiet | tee -a "$OUT/sweeps.txt"
  done
  ls -la /tmp/sw_scan_1m/designs | head -3; du -sh /tmp/sw_*/designs | tee -a "$OUT/sweeps.txt"
  mkdir -p "$OUT/paper/designs" && cp /tmp/sw_paper/designs/*.parquet "$OUT/paper/designs/" && cp /tmp/sw_paper/baselines.parquet /tmp/sw_paper/manifest.json "$OUT/paper/"
fi
if [[ $1 == B ]]; then
  timeout 100 python benchmarks/integrator.py --device cuda --sizes 1,1024,65536,262144,1048576 --precisions float64,float32 --steps 20000 2>&1 | quiet | tail -13 | tee "$OUT/integrator.txt"
  timeout 240 python benchmarks/integrator.py --device cuda --sizes 65536,262144 --steps 5000 --peers jax --jax-device cuda:0 2>&1 | quiet | tail -14 | tee "$OUT/peers_gpu.txt"
  timeout 200 python benchmarks/memory_scan.py --designs 1000000,10000000 --chunks 262144 --device cuda 2>&1 | quiet | tail -8 | tee "$OUT/memory.txt"
fi

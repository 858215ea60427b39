#!/usr/bin/env bash
# The README's robustness tables: `vprbench compare --robustness` on the embedded Nordland pair and
# on Gardens Point day_left -> day_right and day_right -> night_right, written to reports/robustness-*/.
# Seeded methods (flynet, flynet+seqslam, flynet+cann) run with seeds 0-4, the others once.
# Usage: bash benchmarks/robustness.sh [GARDENS_POINT_ROOT]
set -euo pipefail
GP=${1:-../shared/data/gardens_point_walking}
VPRBENCH=${VPRBENCH:-.venv/bin/vprbench}
S="--seeds 0-4"
M="--method sad --method seqslam --method flynet --method flynet+seqslam --method flynet+cann --method prior"
$VPRBENCH compare --robustness $S $M --dataset nordland-100 --reference summer --query fall --warmup 0 --output reports/robustness-nordland-fall --force
$VPRBENCH compare --robustness $S $M --dataset nordland-100 --reference summer --query winter --warmup 0 --output reports/robustness-nordland-winter --force
$VPRBENCH compare --robustness $S $M --dataset gardens-point --root "$GP" --reference day_left --query day_right --warmup 0 --output reports/robustness-gardens-day --force
$VPRBENCH compare --robustness $S $M --dataset gardens-point --root "$GP" --reference day_right --query night_right --warmup 0 --output reports/robustness-gardens-night --force

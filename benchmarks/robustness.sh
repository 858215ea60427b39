#!/usr/bin/env bash
# The README's robustness tables: `vprbench compare --robustness` on the embedded Nordland pair and
# on Gardens Point day_right -> night_right, written to reports/robustness-*/.
# Usage: bash benchmarks/robustness.sh [GARDENS_POINT_ROOT]
set -euo pipefail
GP=${1:-../shared/data/gardens_point_walking}
VPRBENCH=${VPRBENCH:-.venv/bin/vprbench}
M="--method sad --method seqslam --method flynet --method flynet+seqslam --method flynet+cann --method prior"
$VPRBENCH compare --robustness $M --dataset nordland-100 --reference summer --query fall --warmup 0 --output reports/robustness-nordland-fall --force
$VPRBENCH compare --robustness $M --dataset nordland-100 --reference summer --query winter --warmup 0 --output reports/robustness-nordland-winter --force
$VPRBENCH compare --robustness $M --dataset gardens-point --root "$GP" --reference day_left --query day_right --warmup 0 --output reports/robustness-gardens-day --force
$VPRBENCH compare --robustness $M --dataset gardens-point --root "$GP" --reference day_right --query night_right --warmup 0 --output reports/robustness-gardens-night --force

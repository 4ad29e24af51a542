#!/usr/bin/env bash
# README command 1: set up (idempotent) and run the paper's experiment as a closed loop of real ROS 2
# nodes (lockstep, spring attached, s = 3), recorded to runs/, with its report; then the offline
# Table-1 comparison of all four configurations.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
./scripts/setup.sh
mkdir -p runs
name="paper-spring-s3-$(date +%Y%m%d-%H%M%S)"
.venv/bin/rfpt-run --mode lockstep --spring --steps 3 "$@"
echo
.venv/bin/rfpt-experiment --table

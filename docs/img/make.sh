#!/usr/bin/env bash
# Regenerates the README's picture: the trajectories page of `synform report` for the
# default scenario in virtual time (deterministic: the same code draws the same figure).
# Run from anywhere; SYNFORM overrides the CLI (default: the checkout's .venv/bin/synform).
set -euo pipefail
cd "$(dirname "$0")/../.."
SYNFORM=${SYNFORM:-.venv/bin/synform}
RUN=$(mktemp -d "${TMPDIR:-/tmp}/synform-readme.XXXXXX")
trap 'rm -rf "$RUN"' EXIT
"$SYNFORM" sim default --out "$RUN/run" >/dev/null
"$SYNFORM" report "$RUN/run" >/dev/null
cp "$RUN/run/report/trajectories.png" docs/img/default_trajectories.png
echo "docs/img/default_trajectories.png"

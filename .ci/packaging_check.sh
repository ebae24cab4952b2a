#!/usr/bin/env bash
# Packaging check (issue 11): a plain, non-editable `pip install .` into a fresh virtual environment, then
# `companion demo --report DIR` run from a folder outside the checkout. It proves that the wheel carries everything
# a user needs: the packages, the compiled plant kernel and configs/ (as data files, found by
# mavlink_bridge/resources.py), with no path that only works inside a clone.
#
# The install is made from a copy of the checkout's files (tracked + untracked-but-not-ignored), so the build never
# writes build/ or *.egg-info into the working tree. About 1-2 minutes (most of it pip resolving the dependencies).
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
python="${PYTHON:-python3}"
work="$(mktemp -d -t packaging-check-XXXXXX)"
trap 'rm -rf "$work"' EXIT

echo "packaging check: copying the checkout to $work/src"
mkdir -p "$work/src"
(cd "$repo" && git ls-files -z --cached --others --exclude-standard | xargs -0 -I{} cp --parents {} "$work/src/")

echo "packaging check: fresh venv + pip install . (not editable)"
"$python" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install --quiet --upgrade pip
"$work/venv/bin/python" -m pip install --quiet "$work/src"
rm -rf "$work/src"  # nothing below may read the copy: the installed wheel has to be enough

echo "packaging check: companion demo from $work/elsewhere"
mkdir -p "$work/elsewhere"
cd "$work/elsewhere"
env -u MPC_COMPANION_CONFIG_DIR "$work/venv/bin/companion" demo --report "$work/elsewhere/report"
"$work/venv/bin/python" - "$work/elsewhere/report/metrics.json" <<'PY'
import json, sys
metrics = json.load(open(sys.argv[1]))
results = {name: run["result"] for name, run in metrics.items()}
assert all(r == "ok" for r in results.values()), results
print("packaging check: ok", {name: round(run["rmse_m"], 4) for name, run in metrics.items()})
PY

#!/usr/bin/env bash
# Runs every integrator candidate of docs/benchmarks.md ("Integrators: cost against accuracy")
# on the four configurations, each beside RK4 at 1000 substeps per tick (the reference), in
# process and lockstep: OUT_DIR/<config>-<candidate>/ (OUT_DIR relative to the repository;
# default runs/integrators; the reference runs are kept when they exist, the candidates are
# run again). Then: python3 examples/integrators/table.py OUT_DIR. About 3 min on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/../.."
M=${MRM:-target/release/mrm}
O=${1:-runs/integrators}
mkdir -p "$O"
declare -A CFG=(
  [paper_2dof]="configs/paper_2dof.toml --duration 20"
  [six_dof]="configs/six_dof.toml --duration 10"
  [seven_dof]="configs/seven_dof_assembly.toml --duration 5"
  [contact]="examples/integrators/contact.toml --duration 6"
)
run() { # NAME CONFIG SETS...
  local name=$1 cfg=$2
  shift 2
  rm -rf "$O/$name"
  # shellcheck disable=SC2086
  $M run ${CFG[$cfg]} --in-process --no-csv --no-reference "$@" --out "$O/$name" -q > /dev/null
}
for c in paper_2dof six_dof seven_dof contact; do
  echo "== $c =="
  [ -d "$O/$c-ref" ] || run "$c-ref" "$c" --set plant.integrator=rk4 --set plant.substeps=1000
  run "$c-rk4x10" "$c" --set plant.integrator=rk4
  for n in 10 6 5 4; do
    run "$c-ad$n" "$c" --set plant.integrator=rk4_adaptive --set plant.substeps=$n --set plant.contact_substeps=$n
  done
  # The default; with obstacles only: elsewhere no tick is in contact and the run is rk4_adaptive at 5's.
  if [ "$c" = contact ]; then
    run "$c-ad5c80" "$c" --set plant.integrator=rk4_adaptive --set plant.substeps=5 --set plant.contact_substeps=80
  fi
  for t in 10 20 30; do
    run "$c-ros$t" "$c" --set plant.integrator=ros34pw2 --set plant.substeps=1 --set plant.tolerance=$t
  done
done

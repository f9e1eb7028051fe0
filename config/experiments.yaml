# The paper's comparison (Tables I and II) reproduced by scripts/run_paper_experiments (make experiments).
# Validated by EXPERIMENTS_SCHEMA (dra_mppi_ros.experiments.campaign). Paths relative to the working
# directory, except scenarios and planner_config, which are looked up in config/ when not found there.
# The stress suite and the open-space scenarios are a second campaign, config/experiments_stress.yaml
# (30 runs per cell, the four planners, seeds 20000+), so that this one stays the paper's and `make experiments`
# stays feasible:
#   make experiments ARGS="--config config/experiments_stress.yaml"
#
# Generated from dra_mppi_ros.experiments.campaign.EXPERIMENTS_SCHEMA by scripts/write_configs; do not edit it here:
# edit the schema (defaults, docs), then rerun scripts/write_configs (--check names the files that differ).

runs: 100             # runs per scenario x planner (paper: 100); range >= 1
# base seed, run i uses seed + i; null: each scenario's seed. 20000: seeds no tuning or validation run of this project
# used (the first wave tuned on 0-99, the sweeps on 1000+, their validation used 5000+; docs/results/sweep.md);
# range >= 0
seed: 20000
jobs: 2               # parallel run processes (0: one per CPU); range >= 0
planners: [dra_mppi, vanilla_mppi, sh_mpc, frenet]  # registered planners (default: the paper's four, Tables I and II)
# scenario YAML files (relative to the working directory or config/); Table I: 4, 8, 12 pedestrians uni-modal; Table II:
# 8 pedestrians multi-modal
scenarios:
  - scenarios/corridor_4_unimodal.yaml
  - scenarios/corridor_8_unimodal.yaml
  - scenarios/corridor_12_unimodal.yaml
  - scenarios/corridor_8_multimodal.yaml
planner_config: null  # planner YAML; null: config/planner.yaml
out: results/bags     # bag folder: OUT/<scenario>/<scenario>_<planner>_<i>.bag (not committed)
results: RESULTS.md   # the report (tables, figures, commit, machine, date)
plots: docs/results   # box plots and CSV tables referenced from the report (committed)
# one run's wall time in one process, for the first estimate (measured here: 9.2 s mean over the 16 configurations, 4
# planners); range >= 0
seconds_per_run: 9.0
clear_margin: 10.0    # 'clearly higher' success rate in the report's checks: at least this many points; range >= 0

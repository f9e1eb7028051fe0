# The paper's comparison (Tables I and II) reproduced by scripts/run_paper_experiments (make experiments).
# Validated by EXPERIMENTS_SCHEMA (dra_mppi_ros.experiments.campaign). Paths relative to the working
# directory, except scenarios and planner_config, which are looked up in config/ when not found there.
# The stress suite and the open-space scenarios are a second campaign, config/experiments_stress.yaml
# (30 runs per cell, the four planners, seeds 20000+), so that this one stays the paper's and `make experiments`
# stays feasible:
#   make experiments ARGS="--config config/experiments_stress.yaml"
runs: 100                    # runs per scenario x planner (paper: 100)
seed: 20000                  # base seed, run i uses seed + i: seeds no tuning or validation run of this project used (the
                             # first wave tuned on 0-99, the sweeps on 1000+, their validation used 5000+; docs/results/sweep.md)
jobs: 2                      # parallel run processes (0: one per CPU)
planners: [dra_mppi, vanilla_mppi, sh_mpc, frenet]   # the paper's four (Tables I and II)
scenarios:                   # Table I: 4, 8, 12 pedestrians uni-modal; Table II: 8 pedestrians multi-modal
  - scenarios/corridor_4_unimodal.yaml
  - scenarios/corridor_8_unimodal.yaml
  - scenarios/corridor_12_unimodal.yaml
  - scenarios/corridor_8_multimodal.yaml
planner_config: null         # planner YAML; null: config/planner.yaml
out: results/bags            # bags: OUT/<scenario>/<scenario>_<planner>_<i>.bag (not committed)
results: RESULTS.md          # the report (tables, figures, commit, machine, date)
plots: docs/results          # box plots and CSV tables referenced from the report (committed)
seconds_per_run: 9.0         # one run's wall time in one process (measured here: 9.2 s mean over the 16 configurations, 4 planners), for the first estimate
clear_margin: 10.0           # "clearly higher" success rate in the report's checks: at least this many points

# The stress suite (head-on, dense, fast, oblivious, narrow, multimodal) and the open-space scenarios, beside the paper's four (config/experiments.yaml):
#   scripts/run_paper_experiments --config config/experiments_stress.yaml [--runs 100]
#   make experiments ARGS="--config config/experiments_stress.yaml"
# Validated by EXPERIMENTS_SCHEMA (dra_mppi_ros.experiments.campaign). 30 runs per cell: 10 scenarios x 4 planners
# x 30 = 1200 runs; on 2 idle cores about 1.5 h (the MPPI planners ~1.5 s per run and process, sh_mpc and frenet
# ~10 s); --planners dra_mppi,vanilla_mppi for the two MPPI rows in ~20 min; --runs 100 for the targets' cells.
# Seeds 20000 + i, as the paper's campaign: no tuning or validation run of this project used them (the sweeps
# tune on 1000 + i and validated on 5000 + i, docs/results/sweep.md).
runs: 30                     # runs per scenario x planner (--runs 100 for the targets' cells)
seed: 20000                  # base seed, run i uses seed + i (unseen by tuning and validation)
jobs: 2                      # parallel run processes (0: one per CPU)
planners: [dra_mppi, vanilla_mppi, sh_mpc, frenet]
scenarios:
  - scenarios/stress_headon_12.yaml       # 12 pedestrians, all oncoming
  - scenarios/stress_dense_16.yaml
  - scenarios/stress_dense_20.yaml
  - scenarios/stress_fast_12.yaml         # 1.6 m/s mean preferred speed
  - scenarios/stress_oblivious_12.yaml    # simulator.robot_force_factor 0: pedestrians ignore the robot
  - scenarios/stress_narrow_8.yaml        # 4 m corridor
  - scenarios/stress_multimodal_12.yaml   # Markov-chain walkers, mixture predictions
  - scenarios/open_circle_crossing_5.yaml       # open space, CrowdNav circle crossing
  - scenarios/open_circle_crossing_15.yaml
  - scenarios/open_parallel_traffic_10.yaml     # open space, parallel traffic
planner_config: null         # planner YAML; null: config/planner.yaml (planner_paper.yaml: the paper configuration)
out: results/bags_stress     # bags: OUT/<scenario>/<scenario>_<planner>_<i>.bag (not committed)
results: docs/results/stress/RESULTS_stress.md  # the stress report (RESULTS.md stays the paper's)
plots: docs/results/stress   # box plots and CSV tables referenced from the stress report
seconds_per_run: 6.0         # one run's wall time in one process (mean over the four planners), for the first estimate
clear_margin: 10.0           # "clearly higher" success rate in the report's checks: at least this many points

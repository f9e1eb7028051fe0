# One campaign, scripts/run_paper_experiments (make experiments), one report (RESULTS.md): the paper's part
# (scenarios x planners x runs: Tables I and II), the stress part (stress_scenarios x stress_planners x stress_runs:
# the stress suite and open space) and one DRA-MPPI run per scenario without pedestrians (free_runs: the reference
# of the duration targets), all in one pool interleaved by run index, one --skip-existing resume, one scoring pass.
# Validated by EXPERIMENTS_SCHEMA (dra_mppi_ros.experiments.campaign); the targets' thresholds are in
# dra_mppi_ros.evaluation.targets. Paths relative to the working directory, except scenarios, stress_scenarios and
# planner_config, which are looked up in config/ when not found there.
# Time on this 2-core machine (2 processes), measured from a clean clone of 1ff8ada on 2026-12-20: 1600 + 2000 + 14
# runs in 54 min and their scoring in 5 min (3587 s, 59.8 min in all). Scaled from earlier measurements by the same
# factor (not measured again): --quick (20 runs per cell, both parts) ~12 min, --no-stress (the paper's part)
# ~30 min, --stress-only ~26 min.
#
# Generated from dra_mppi_ros.experiments.campaign.EXPERIMENTS_SCHEMA by scripts/write_configs; do not edit it here:
# edit the schema (defaults, docs), then rerun scripts/write_configs (--check names the files that differ).

runs: 100                # the paper's part: runs per scenario x planner (paper: 100); range >= 1
# base seed of both parts, run i uses seed + i; null: each scenario's seed. 20000: seeds no tuning or validation run of
# this project used (the first wave tuned on 0-99, the sweeps on 1000+ and 30000+, their checks used 5000+ and 40000+;
# docs/results/sweep.md); range >= 0
seed: 20000
jobs: 2                  # parallel run processes (0: one per CPU); range >= 0
# the paper's part: registered planners (default: the paper's four, Tables I and II)
planners: [dra_mppi, vanilla_mppi, sh_mpc, frenet]
# the paper's part: scenario YAML files (relative to the working directory or config/); Table I: 4, 8, 12 pedestrians
# uni-modal; Table II: 8 pedestrians multi-modal
scenarios:
  - scenarios/corridor_4_unimodal.yaml
  - scenarios/corridor_8_unimodal.yaml
  - scenarios/corridor_12_unimodal.yaml
  - scenarios/corridor_8_multimodal.yaml
stress_runs: 100         # the stress part: runs per scenario x planner (the targets' 100); range >= 1
# the stress part: planners (the targets are DRA-MPPI's, their Fisher test is against Vanilla MPPI; sh_mpc and frenet
# take ~2x longer per run)
stress_planners: [dra_mppi, vanilla_mppi]
# the stress part: the stress suite (stress_*: head-on, dense, fast, oblivious, narrow, multi-modal) and open space
# (open_*: the no-freezing targets)
stress_scenarios:
  - scenarios/stress_headon_12.yaml
  - scenarios/stress_dense_16.yaml
  - scenarios/stress_dense_20.yaml
  - scenarios/stress_fast_12.yaml
  - scenarios/stress_oblivious_12.yaml
  - scenarios/stress_narrow_8.yaml
  - scenarios/stress_multimodal_12.yaml
  - scenarios/open_circle_crossing_5.yaml
  - scenarios/open_circle_crossing_15.yaml
  - scenarios/open_parallel_traffic_10.yaml
# one DRA-MPPI run per scenario without pedestrians (<scenario>_free), the reference of the duration targets (only when
# a part runs dra_mppi)
free_runs: true
planner_config: null     # planner YAML; null: config/planner.yaml
out: results/bags        # bag folder: OUT/<scenario>/<scenario>_<planner>_<i>.bag (not committed)
results: RESULTS.md      # the report (tables, targets, figures, commit, machine, date)
plots: docs/results      # box plots and CSV tables referenced from the report (committed)
# one run's wall time in one of 2 processes by planner (s), for the first estimate (measured here: the means of the
# outcomes' wall_time over the full campaign of d4a4ed4, K = 1000); a planner not listed: the largest
seconds_per_run: {dra_mppi: 1.6, vanilla_mppi: 1.3, sh_mpc: 3.7, frenet: 2.2}
# one bag's scoring time in one process (s), for the estimate (measured here: 3614 bags in 4 min 43 s, 2 processes);
# range >= 0
seconds_per_score: 0.16
# one bag's size on disk (MB), for the free-space check before the runs (measured here: 3614 bags of the full campaign,
# 15.3 GB, 4.2 MB each on average); range >= 0
megabytes_per_bag: 4.5
clear_margin: 10.0       # 'clearly higher' success rate in the report's checks: at least this many points; range >= 0

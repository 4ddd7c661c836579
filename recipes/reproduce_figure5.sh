#!/usr/bin/env bash
# Every run of the comparison of the paper's Figure 5 (and its ablations), one after another, then
# the figure. Each run is resumable: rerunning the script skips finished runs (summary.json at the
# budget) and resumes killed ones from their last checkpoint, so it can be split across machines
# by TASKS / ALGOS / SEEDS:
#
#   bash recipes/reproduce_figure5.sh                          # everything below
#   TASKS=slippery_push ALGOS="ppo sac" SEEDS=0 bash recipes/reproduce_figure5.sh
#   DRY_RUN=1 bash recipes/reproduce_figure5.sh                # list the runs, run nothing
#   MISSING_REPLAY_BUFFER=empty bash recipes/reproduce_figure5.sh  # resume off-policy runs moved without
#                                                              # their replay buffers (recorded in summary.json)
#
# Budgets (env steps): the skill-based methods and PPO at 1M, SAC and HAC at 300k (one gradient
# step per env step makes SAC the slowest per env step on CPU; HAC makes 0.8, at two levels); the
# issue's plan (issue 12). Speeds measured so far: docs/baselines.md.
# behaviour_prior needs a behaviour prior of the task's family; only the block one is shipped
# (behaviour_block), so it does not run on complex_hook.
set -euo pipefail
cd "$(dirname "$0")/.."

ROOT=${ROOT:-runs/figure5}
RESKILL=${RESKILL:-"python -m reskill_rl.cli"}   # or: reskill (the installed command)
TASKS=${TASKS:-$($RESKILL envs --names figure5)}  # the task registry's (reskill_rl/envs/registration.py)
ALGOS=${ALGOS:-"reskill reskill_no_residual reskill_no_prior spirl behaviour_prior ppo sac hac"}
SEEDS=${SEEDS:-"0 1 2"}

budget() {
  case "$1" in
    sac|hac) echo 300000 ;;
    *) echo 1000000 ;;
  esac
}

for task in $TASKS; do
  for algo in $ALGOS; do
    if [[ $algo == behaviour_prior && $task == complex_hook ]]; then
      continue  # no shipped hook behaviour prior
    fi
    for seed in $SEEDS; do
      out="$ROOT/$task/$algo/seed$seed"
      steps=$(budget "$algo")
      if [[ -f $out/summary.json ]] && grep -q "\"env_steps\": $steps," "$out/summary.json"; then
        continue  # finished
      fi
      if [[ -f $out/config.json ]]; then
        cmd="$RESKILL train --resume $out --env-steps $steps"
        if [[ $algo == sac || $algo == spirl || $algo == hac ]]; then
          cmd="$cmd --missing-replay-buffer ${MISSING_REPLAY_BUFFER:-refuse}"
        fi
      else
        cmd="$RESKILL train --algo $algo --task $task --seed $seed --env-steps $steps --out $out"
      fi
      echo "$cmd"
      if [[ -z ${DRY_RUN:-} ]]; then
        $cmd
      fi
    done
  done
done

if [[ -z ${DRY_RUN:-} ]]; then
  $RESKILL compare "$ROOT" --out "$ROOT/figure5.png"
fi

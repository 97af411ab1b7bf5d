#!/bin/bash
# Train the five ECNs one after another (one process at a time, nice 5) with the ECN training
# human policy (ECN_POLICY, default the session-4 policy models/human_policy_pool/
# hcn10_avg_13862380: ECNs trained with the 19.0 M policy (hcn15_avg_19001984) transferred worse to
# the sample bags, docs/ecn_training.md "Human policy") and the four of models/human_policy_pool
# (gait-style randomization), then produce every result of docs/ecn_training.md and store them
# in the model cards.
# Logs: runs/ecn/<terrain>/train.log, runs/ecn/*.log (gitignored). ~13 min training with JOBS=2
# (three seeds and a distillation per terrain) + ~6 min.
# JOBS=2 scripts/ecn_train_all.sh trains two terrains at a time (each is single-threaded and
# seeded, so the models are the same as with JOBS=1).
cd "$(dirname "$0")/.." && . ./env.sh   # before set -u: colcon's setup reads unset variables
set -u
mkdir -p runs/ecn
ECN_POLICY="${ECN_POLICY:-models/human_policy_pool/hcn10_avg_13862380}"
# gait-style randomization: episodes cycle through ECN_POLICY and the pool
EXTRA=""
for p in hcn_6358864 hcn_7073616 hcn_8486736 hcn4_7483216; do
  EXTRA="$EXTRA --extra-policy models/human_policy_pool/$p"
done
: > runs/ecn/train_all.log
train_one() {
  local t=$1
  mkdir -p runs/ecn/$t
  local start=$(date +%s)
  nice -n 5 python3 -m exo_sim.cli train-ecn --terrain $t --policy "$ECN_POLICY" \
    --out models/ecn_$t --log runs/ecn/$t $EXTRA > runs/ecn/$t/train.log 2>&1
  echo "$t rc=$? wall $(( $(date +%s) - start )) s" >> runs/ecn/train_all.log
}
export -f train_one
export EXTRA ECN_POLICY
printf '%s\n' level incline_5 decline_5 incline_10 decline_10 \
  | xargs -P "${JOBS:-1}" -I{} bash -c 'train_one {}'
rm -rf out/ecn_sim out/ecn_eval out/ecn_delay out/ecn_delay_sim
nice -n 5 python3 scripts/ecn_sim_table.py --policy "$ECN_POLICY" --out out/ecn_sim --write-cards > runs/ecn/sim_table.log 2>&1
nice -n 5 exo-eval evaluate --bags data/samples --models models --out out/ecn_eval --quiet \
  > runs/ecn/eval.log 2>&1
nice -n 5 exo-eval delay-input --model models/ecn_level \
  --bag data/samples/SCHWARTZ_level_1.2 --out out/ecn_delay > runs/ecn/delay.log 2>&1
nice -n 5 exo-eval delay-input --model models/ecn_level \
  --timeseries out/ecn_sim/level/1.2/none/timeseries.csv --out out/ecn_delay_sim \
  --figure docs/figures/ecn_delay_input_sim.png > runs/ecn/delay_sim.log 2>&1
exo-eval card-metrics --eval out/ecn_eval --delay out/ecn_delay/delay_input.json \
  > runs/ecn/cards.log 2>&1
tail -n 1 runs/ecn/sim_table.log
echo "ecn_train_all: done (runs/ecn/train_all.log, out/ecn_sim, out/ecn_eval, out/ecn_delay*)"

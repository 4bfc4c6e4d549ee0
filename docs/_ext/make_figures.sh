#!/usr/bin/env bash
# Regenerates the figures (docs/img) and the printed outputs (docs/snippets/*.txt) the docs
# show, with the installed etmpc: `docs/_ext/make_figures.sh` from the repository root (about
# 30 s). Run it after a change that moves the numbers, and update the prose that quotes them.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cd "$work"
img="$root/docs/img" snip="$root/docs/snippets"
etmpc paper --out results > "$snip/paper.txt"
etmpc demo --out results > "$snip/demo.txt"
python "$root/examples/pendulum.py" --steps 60 --out results/pendulum > "$snip/pendulum.txt"
python "$root/examples/cartpole.py" --out results/cartpole > "$snip/cartpole.txt"
etmpc tradeoff --out results/tradeoff > "$snip/tradeoff.txt" 2> /dev/null
etmpc sweep --deltas 0,0.4,0.8 --trials 2 --out results/sweep > "$snip/sweep.txt" 2> /dev/null
python "$root/docs/snippets/your_system.py" > "$snip/your_system.txt"
cp results/figure1.png results/compensator.png results/pendulum/pendulum.png results/cartpole/cartpole.png \
   results/tradeoff/tradeoff.png results/sweep/sweep.png oscillator.png oscillator_lssvr.png "$img/"
cat "$snip/paper.txt" "$snip/tradeoff.txt" "$snip/sweep.txt"

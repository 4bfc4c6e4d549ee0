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
python "$root/docs/_ext/concept_figures.py" "$img"   # the drawings of guide/concepts.md
etmpc paper --out results > "$snip/paper.txt"
etmpc demo --out results > "$snip/demo.txt"
python "$root/examples/pendulum.py" --out results/pendulum > "$snip/pendulum.txt"
python "$root/examples/cartpole.py" --out results/cartpole > "$snip/cartpole.txt"
etmpc tradeoff --out results/tradeoff > "$snip/tradeoff.txt" 2> /dev/null
etmpc sweep --deltas 0,0.4,0.8 --trials 2 --out results/sweep > "$snip/sweep.txt" 2> /dev/null
python "$root/docs/snippets/your_system.py" > /dev/null  # its outputs are in your-system.md
cp results/figure1.png results/compensator.png results/pendulum/pendulum.png results/cartpole/cartpole.png \
   results/tradeoff/tradeoff.png results/sweep/sweep.png oscillator.png oscillator_lssvr.png "$img/"
cat "$snip/paper.txt" "$snip/tradeoff.txt" "$snip/sweep.txt"
# The pages that must read on GitHub keep their outputs inline: refresh each block marked
# "<!-- docs-test: same-as PATH -->" with the file (tests/test_docs.py checks they agree).
python - "$root" <<'PY'
import re, sys
from pathlib import Path
root = Path(sys.argv[1])
marked = re.compile(r"(<!-- docs-test: same-as (\S+) -->\n```text\n)(.*?)(```)", re.S)
for page in [root / "README.md", *sorted((root / "docs").rglob("*.md"))]:
    text = page.read_text(encoding="utf-8")
    new = marked.sub(lambda m: m[1] + (root / m[2]).read_text(encoding="utf-8") + m[4], text)
    if new != text:
        page.write_text(new, encoding="utf-8")
PY

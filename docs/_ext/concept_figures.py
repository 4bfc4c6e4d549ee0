"""The two drawings of docs/guide/concepts.md: the controller's block diagram and the timeline of
one event-triggered cycle. Schematic (no simulation); make_figures.sh runs it:
``python docs/_ext/concept_figures.py docs/img``."""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import FancyBboxPatch  # noqa: E402


def box(ax, xy, w, h, title, text, colour):
    x, y = xy
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.02", fc=colour, ec="k", lw=1.2))
    ax.text(x + w / 2, y + h - 0.09, title, ha="center", va="top", fontsize=11, weight="bold")
    ax.text(x + w / 2, y + h / 2 - 0.1, text, ha="center", va="center", fontsize=8.5, linespacing=1.4)


def arrow(ax, a, b, label="", where=(0, 0), **kw):
    ax.annotate("", xy=b, xytext=a, arrowprops=dict(arrowstyle="-|>", lw=1.4, color="k", **kw))
    if label:
        ax.text(*where, label, fontsize=8.5, ha="center", va="center", style="italic",
                bbox=dict(fc="white", ec="none", pad=0.5))  # fmt: skip


def block_diagram(path):
    fig, ax = plt.subplots(figsize=(11, 5.2))
    ax.set(xlim=(0, 11), ylim=(0, 5.2), aspect="equal")
    ax.axis("off")
    w, h = 2.3, 1.25
    box(ax, (0.3, 3.6), w, h, "plant", "x⁺ = f(x, u) + d(x, u)\nd unknown", "#f2f2f2")
    box(ax, (3.4, 3.6), w, h, "learner g", "OnlineLSSVR: learns\nd_k = x_(k+1) − f(x_k, u_k)", "#dbe9f6")
    box(
        ax,
        (6.5, 3.6),
        w,
        h,
        "ε estimate",
        "eps_safety × the largest\none-step error of f + g\nover eps_window steps",
        "#dbe9f6",
    )
    box(ax, (6.5, 1.1), w, h, "trigger", "paper rules (19)–(21),\nquiet region, horizon lapse,\nsafety rule", "#fde9c9")
    box(
        ax,
        (3.4, 1.1),
        w,
        h,
        "MPC",
        "solves (11) on f + g\nfrom x: a plan of N inputs\n(only when triggered)",
        "#e2f0d9",
    )
    box(ax, (0.3, 1.1), w, h, "control law (13)", "the plan's input j,\nthen h(x) once the\nplan is spent", "#e2f0d9")
    arrow(ax, (2.6, 4.22), (3.4, 4.22), "x_k", (3.0, 4.45))
    arrow(ax, (5.7, 4.22), (6.5, 4.22), "errors", (6.1, 4.45))
    arrow(ax, (7.65, 3.6), (7.65, 2.35), "bound ε", (8.15, 2.95))
    arrow(ax, (2.0, 3.6), (6.9, 2.35), "x_k − r*, e(k|s)", (3.35, 3.42))
    arrow(ax, (6.5, 1.72), (5.7, 1.72), "solve?", (6.1, 2.0))
    arrow(ax, (3.4, 1.72), (2.6, 1.72), "plan", (3.0, 2.0))
    arrow(ax, (4.55, 3.6), (4.55, 2.35), "f + g", (4.95, 2.95))
    arrow(ax, (1.45, 2.35), (1.45, 3.6), "u_k", (1.15, 2.95))
    note = "once per sample k: learn from the last transition, decide, solve if told to, apply the next input"
    ax.text(5.5, 0.45, note, ha="center", fontsize=9)  # fmt: skip
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def timeline(path):
    N = 6  # the horizon: a plan of N inputs, applied at k = s … s + N − 1
    rng = np.random.default_rng(3)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(11, 5.8), height_ratios=[2.2, 1.4], sharex=True)
    # the plan made at s = 0 (N + 1 predicted states) and the measured state drifting away from it
    k = np.arange(N + 2)
    plan = 1.6 * np.exp(-0.35 * k)
    meas = plan + np.concatenate([[0], np.cumsum(0.05 + 0.03 * rng.random(N + 1))])
    top.plot(k[: N + 1], plan[: N + 1], "C0--o", label="plan x̂(k|s) made at the solve s = 0, applied open loop")
    top.plot(k, meas, "k-o", label="measured x_k")
    for i in range(1, N + 1):
        top.vlines(i, plan[i], meas[i], color="C3", lw=2)
    top.text(N + 0.1, (plan[N] + meas[N]) / 2, "e(k|s) = ‖x_k − x̂(k|s)‖", color="C3", ha="left", fontsize=9)
    top.plot([N + 1, N + 2, N + 3], meas[N + 1] * np.exp(-0.35 * np.arange(3)), "C2--o",
             label="the next plan, solved at k = N + 1")  # fmt: skip
    top.axhline(0, color="0.5", lw=0.8, ls=":")
    top.text(N + 3.1, 0.05, "r*", color="0.4")
    top.set(ylabel="‖x − r*‖ (schematic)", title=f"one event-triggered cycle (horizon N = {N})")
    top.legend(fontsize=8.5, loc="upper right")
    cells = [("solve at s", "initial, or\na rule fired", "#e2f0d9"), ("j = 0", "(19)", "#fde9c9")]
    cells += [(f"j = {j}", "(20), (21)", "#fde9c9") for j in range(1, N - 1)]
    cells += [(f"j = {N - 1}", "(20), (21);\nplan spent:\ninput h(x)", "#fde9c9")]
    cells += [(f"j = {N}", "horizon\nlapse:\nsolve", "#e2f0d9")]
    for i, (head, body, colour) in enumerate(cells):
        bottom.add_patch(FancyBboxPatch((i - 0.42, 0.08), 0.84, 0.84, boxstyle="round,pad=0.02", fc=colour, ec="k"))
        bottom.text(i, 0.78, head, ha="center", fontsize=8.5, weight="bold")
        bottom.text(i, 0.42, body, ha="center", va="center", fontsize=7.5)
    bottom.text(N + 1.6, 0.5, "… the next cycle\n(j from 0 again)", fontsize=8.5, va="center")
    bottom.set(ylim=(0, 1), yticks=[], xlabel="step k = s + 1 + j (the solve at s = 0)")
    bottom.set_title(
        "each step the trigger compares its rule's two sides: a solve when the left side (a bound on the cost "
        "increase) passes the right side",
        fontsize=9,
    )
    for a in (top, bottom):
        a.set_xticks(np.arange(N + 4))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
    block_diagram(out / "concept_loop.png")
    timeline(out / "concept_cycle.png")

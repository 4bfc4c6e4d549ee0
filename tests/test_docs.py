"""Every Python code block of README.md and docs/**/*.md runs, and prints what the page says.

How a page is read (the conventions for whoever writes the docs):

* The ```python blocks of a page run in order, in one namespace per page (a reader goes top to
  bottom), in a fresh temporary working directory, with matplotlib's Agg backend.
* A ```text block that follows a ```python block with only blank lines between is what that
  block prints. It is compared with doctest's checker: ``...`` matches anything (a solve time),
  and runs of whitespace compare equal.
* ``<!-- docs-test: skip REASON -->`` on the line before a block leaves it out (a loop on a real
  plant, a cluster). :data:`SKIPPED` lists every such block, so that a new one is a decision.
* ``<!-- docs-test: same-as PATH -->`` before a ```text block: the block is a copy of the file
  (an output ``docs/_ext/make_figures.sh`` wrote), kept inline so that GitHub shows it.
* ``--8<-- "PATH"`` lines inside a block are replaced by the file, as pymdownx.snippets does.
* :data:`PAGE_SETUP` holds the set-up a page declares in its prose ("with mpc, plant and r of
  getting started"): lines of that other page, run first.

Tracebacks name the page and its line. Without docs/ (the wheel's tests run from a copy of
tests/ alone) the tests skip.
"""

from __future__ import annotations

import contextlib
import doctest
import io
import re
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = sorted(
    str(p.relative_to(ROOT)) for p in [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))] if p.is_file()
)

UNICYCLE_SETUP = """\
import numpy as np
import etmpc

model, plant, r = etmpc.Unicycle(dt=0.2), etmpc.Unicycle(dt=0.2, delta=0.4), [5, 8, np.pi]
mpc = etmpc.MPC(model, horizon=20, Q=2 * np.eye(3), R=0.5 * np.eye(2), P=np.eye(3),
                u_min=[-2, -2], u_max=[2, 2], x_min=[-10, -10, -np.inf], x_max=[10, 10, np.inf])
"""

PAGE_SETUP = {
    # "with mpc, plant and r of getting started"
    "docs/guide/triggers.md": ("docs/getting-started.md", UNICYCLE_SETUP),
}
"""Page -> (the page the set-up comes from, its lines, run before the page's blocks)."""

SKIPPED = {
    ("docs/examples.md", "run by tests/test_examples.py"): 2,
    ("docs/guide/your-system.md", "the blocks above, in order"): 1,
    ("docs/guide/experiments.md", "a SLURM cluster"): 1,
}
"""(page, reason) -> the number of blocks the page marks to skip."""

FENCE = re.compile(r"^(?P<indent>[ \t]*)```(?P<lang>[\w-]*)[^\n]*$")
MARK = re.compile(r"^\s*<!--\s*docs-test:\s*(?P<what>skip|same-as)\s*(?P<arg>.*?)\s*-->\s*$")
INCLUDE = re.compile(r"""^(?P<indent>\s*)--8<--\s+["'](?P<path>[^"']+)["']\s*$""")


@dataclass
class Block:
    lang: str
    code: str
    line: int  # of the first line of code, 1-based
    mark: tuple | None  # ("skip", reason) or ("same-as", path)
    after_blank: bool  # only blank lines since the previous block closed


def _include(text: str) -> str:
    out = []
    for line in text.splitlines(keepends=True):
        m = INCLUDE.match(line)
        out.append((ROOT / m["path"]).read_text(encoding="utf-8") if m else line)
    return "".join(out)


def blocks(page: str) -> list[Block]:
    """The fenced blocks of a page, dedented to their fence, includes resolved."""
    lines = (ROOT / page).read_text(encoding="utf-8").splitlines()
    found, i, last_close = [], 0, -10
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, start = m["indent"], i
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        body = [ln[len(indent) :] if ln.startswith(indent) else ln.lstrip() for ln in lines[i + 1 : j]]
        k = start - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        mark = MARK.match(lines[k]) if k >= 0 else None
        between = lines[last_close + 1 : start] if last_close >= 0 else ["x"]
        found.append(
            Block(
                lang=m["lang"],
                code=_include("\n".join(body) + "\n"),
                line=start + 2,
                mark=(mark["what"], mark["arg"]) if mark else None,
                after_blank=all(not ln.strip() for ln in between),
            )
        )
        last_close = i = j
        i += 1
    return found


def _runnable(page):
    """(python block, the text block it prints or None) pairs, the skipped ones left out."""
    bs, pairs = blocks(page), []
    for i, b in enumerate(bs):
        if b.lang != "python" or (b.mark and b.mark[0] == "skip"):
            continue
        nxt = bs[i + 1] if i + 1 < len(bs) else None
        want = nxt if nxt is not None and nxt.lang == "text" and nxt.after_blank and not nxt.mark else None
        pairs.append((b, want))
    return pairs


CHECKER = doctest.OutputChecker()
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def run_page(page: str, namespace: dict) -> None:
    from etmpc.errors import EtmpcWarning

    text = (ROOT / page).read_text(encoding="utf-8")
    for block, want in _runnable(page):
        # Leading newlines so that a traceback's line numbers are the page's.
        code = compile("\n" * (block.line - 1) + block.code, str(ROOT / page), "exec")
        out = io.StringIO()
        with contextlib.redirect_stdout(out), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", EtmpcWarning)
            exec(code, namespace)
        # A warning goes to stderr, not into the output block: the page must say that it appears
        # (by its class name), so that a reader is not surprised by it.
        for name in sorted({w.category.__name__ for w in caught if issubclass(w.category, EtmpcWarning)}):
            assert name in text, f"{page}:{block.line}: the block warns ({name}) and the page does not say so"
        got = out.getvalue()
        if want is not None and not CHECKER.check_output(want.code, got, FLAGS):
            raise AssertionError(
                f"{page}:{block.line}: the block prints something else than the page shows (line {want.line}):\n"
                + CHECKER.output_difference(doctest.Example("", want.code), got, FLAGS)
            )


@pytest.fixture
def docs_env(tmp_path, monkeypatch):
    if not (ROOT / "docs").is_dir():
        pytest.skip("no docs/ beside tests/ (the wheel's tests run from a copy of tests/)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["docs"])
    yield
    plt.close("all")


@pytest.mark.parametrize("page", [p for p in PAGES if any(b.lang == "python" for b in blocks(p))])
def test_the_python_blocks_of_a_page_run_and_print_what_it_shows(page, docs_env):
    namespace: dict = {"__name__": "__docs__"}
    if page in PAGE_SETUP:
        source, code = PAGE_SETUP[page]
        shown = "".join(b.code for b in blocks(source) if b.lang == "python")
        assert all(line in shown.splitlines() for line in code.splitlines()), f"the set-up is not {source}'s"
        exec(code, namespace)
    run_page(page, namespace)


def test_the_skipped_blocks_are_the_listed_ones():
    if not (ROOT / "docs").is_dir():
        pytest.skip("no docs/")
    marked: dict = {}
    for page in PAGES:
        for b in blocks(page):
            if b.mark and b.mark[0] == "skip":
                assert b.lang == "python", f"{page}:{b.line}: only python blocks run, so only they can be skipped"
                key = (page, b.mark[1])
                marked[key] = marked.get(key, 0) + 1
    assert marked == SKIPPED


def test_inline_copies_of_outputs_equal_their_files():
    if not (ROOT / "docs").is_dir():
        pytest.skip("no docs/")
    copies = 0
    for page in PAGES:
        for b in blocks(page):
            if b.mark and b.mark[0] == "same-as":
                copies += 1
                file = (ROOT / b.mark[1]).read_text(encoding="utf-8")
                assert b.code == file, f"{page}:{b.line}: differs from {b.mark[1]}; run docs/_ext/make_figures.sh"
    assert copies >= 1


def test_a_wrong_output_fails_and_a_marked_block_does_not_run(tmp_path):
    # Negative control of the parser and the checker: an output that differs fails, a skipped
    # block does not run, ``...`` matches a number, and a text block after prose is no output.
    page = tmp_path / "probe.md"
    page.write_text(
        "```python\nprint(1 + 1)\n```\n\n```text\n3\n```\n\n"
        "<!-- docs-test: skip never -->\n```python\nraise SystemExit\n```\n\n"
        "```python\nprint('a', 0.123)\n```\n\n```text\na ...\n```\n\nprose\n\n```text\nnot an output\n```\n",
        encoding="utf-8",
    )
    pairs = _runnable(str(page))
    assert [(b.line, w.line if w else None) for b, w in pairs] == [(2, 6), (15, 19)]
    with pytest.raises(AssertionError, match="prints something else"):
        run_page(str(page), {})
    page.write_text(page.read_text(encoding="utf-8").replace("text\n3\n", "text\n2\n"), encoding="utf-8")
    run_page(str(page), {})


def test_the_your_system_script_is_the_pages_blocks():
    # The page ends with its script (docs/snippets/your_system.py) and skips running it: every
    # line of it must then be a line of the blocks the page runs.
    if not (ROOT / "docs").is_dir():
        pytest.skip("no docs/")
    page = {ln.strip() for b, _ in _runnable("docs/guide/your-system.md") for ln in b.code.splitlines()}
    script = (ROOT / "docs" / "snippets" / "your_system.py").read_text(encoding="utf-8").split('"""', 2)[2]
    missing = [ln for ln in script.splitlines() if ln.strip() and ln.strip() not in page]
    assert not missing, missing


def test_the_closed_loop_caption_counts_the_solves_the_your_system_run_prints():
    # closed-loop.md's caption of oscillator_lssvr.png once said 4 solves while the run (whose
    # printed output the page test above holds your-system.md to) made 1
    if not (ROOT / "docs").is_dir():
        pytest.skip("no docs/")
    printed = re.search(r"^lssvr_etmpc +solves +(\d+) ", (ROOT / "docs/guide/your-system.md").read_text(), re.M)
    caption = re.search(r"oscillator of \[your own system\]\(your-system.md\)\s+\((\d+) solves? in 60 steps",
                        (ROOT / "docs/guide/closed-loop.md").read_text())  # fmt: skip
    assert printed and caption and caption.group(1) == printed.group(1) == "1"


def test_the_documented_defaults_of_safety_threshold_are_the_signatures():
    # closed-loop.md once called "measured" the default while the signature and concepts.md said "auto"
    import inspect

    import etmpc

    if not (ROOT / "docs").is_dir():
        pytest.skip("no docs/")
    default = inspect.signature(etmpc.EventTriggeredMPC).parameters["safety_threshold"].default
    said = []
    for page in PAGES:
        text = (ROOT / page).read_text()
        said += [(page, m) for m in re.findall(r'the default,? `safety_threshold="(\w+)"`', text)]
        said += [(page, m) for m in re.findall(r'\| `safety`, `safety_threshold` \| on, `"(\w+)"`', text)]
        said += [(page, m) for m in re.findall(r'`safety_threshold="(\w+)"`, what the default `"(\w+)"`', text)]
    doc = etmpc.EventTriggeredMPC.__doc__
    said += [("docstring", m) for m in re.findall(r'safety_threshold : \{[^}]*\}, default "(\w+)"', doc)]
    defaults = [(p, m if isinstance(m, str) else m[1]) for p, m in said]
    assert len(defaults) >= 3 and all(value == default for _, value in defaults), defaults


def test_every_parameter_of_the_constants_and_the_calibration_has_its_own_entry():
    # samples, safety and seed were one line without a type ("For sampled_state_lipschitz."), and
    # log10_range did not say it is the absolute log10 of the raw κ
    import inspect

    import etmpc

    for func in (etmpc.Constants.compute, etmpc.calibrate_kappa):
        doc = inspect.getdoc(func)
        for name in inspect.signature(func).parameters:
            if name in ("cls", "self"):
                continue
            entry = rf"^(?:\w+, )*{name}(?:, \w+)* : "  # "Q, R, P : array_like" is one entry of three
            assert re.search(entry, doc, re.M), f"{func.__qualname__}: no entry for {name}"
    assert "absolute log₁₀ κ" in inspect.getdoc(etmpc.calibrate_kappa)


def test_input_scale_is_documented_as_the_kernel_uses_it():
    # The pages said "z scaled to about [−1, 1]" (ambiguous for an off-centre box): what the window
    # does is divide by input_scale without centring, and the kernel sees differences only, so
    # shifting every input by a constant changes no prediction.
    import numpy as np

    import etmpc

    rng = np.random.default_rng(0)
    Z, query = rng.uniform(-1, 1, size=(60, 2)), rng.uniform(-1, 1, size=(5, 2))
    y = np.sin(3 * Z[:, 0]) + Z[:, 1] ** 2
    fits = []
    for offset in (np.zeros(2), np.array([11.0, -4.0])):  # a 2–20 cm box's centre, say
        w = etmpc.OnlineLSSVR(window=60, gamma=0.5, c=1e4, input_scale=[9.0, 2.0])
        w.extend(Z * [9.0, 2.0] + offset, y)
        fits.append(w.predict(query * [9.0, 2.0] + offset))
    np.testing.assert_allclose(fits[0], fits[1], rtol=1e-6, atol=1e-9)
    for page in PAGES:
        assert "scaled to about [−1, 1]" not in (ROOT / page).read_text(encoding="utf-8"), page

"""The documentation site (issue 29): every key the loaders accept is documented, every public
name has a docstring, and (slow) the tutorials run, make their figures, and the site builds
with ``mkdocs build --strict``."""
import ast
import html
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from actcrc import docsite

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("runtime", "codegen", "studies", "actcrc", "bench")


def test_every_key_the_loaders_accept_has_a_line_in_the_reference():
    """The pages are made from the loaders' own key sets (codegen.plant.config, urdf_plant,
    studies.sweep, studies.tune): a key added there without a line here fails."""
    assert docsite.undocumented() == []
    assert docsite.undocumented_study_keys() == []
    page = docsite.plant_files_page() + docsite.study_files_page()
    for keys in list(docsite.VALIDATED.values()) + list(docsite._validated_studies().values()):
        for k in keys:
            assert f"`{k}`".replace("<", "&lt;").replace(">", "&gt;") in page, k


def test_a_key_without_documentation_is_caught(monkeypatch):
    monkeypatch.setitem(docsite.VALIDATED, "[simulation]", docsite.VALIDATED["[simulation]"] | {"dt"})
    assert docsite.undocumented() == ["[simulation]: dt"]
    with pytest.raises(SystemExit, match="dt"):
        docsite.plant_files_page()


def _undocumented_names():
    import runtime
    public = {getattr(runtime, n).__name__ for n in runtime.__all__ if isinstance(getattr(runtime, n), type)}
    out = []
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            tree = ast.parse(f.read_text())
            rel = f.relative_to(ROOT)
            if f.name != "__main__.py" and not ast.get_docstring(tree):
                out.append(f"{rel}: module")
            for node in tree.body:
                if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
                    if not ast.get_docstring(node):
                        out.append(f"{rel}: {node.name}")
                    if isinstance(node, ast.ClassDef) and (node.name in public or pkg == "runtime"):
                        out += [f"{rel}: {node.name}.{m.name}" for m in node.body
                                if isinstance(m, ast.FunctionDef) and not m.name.startswith("_")
                                and not ast.get_docstring(m)]
    return out


def test_every_module_public_function_and_class_and_the_runtime_methods_have_a_docstring():
    assert _undocumented_names() == []


def test_every_name_of_the_public_api_is_on_the_python_page():
    import runtime
    page = docsite.python_page()
    assert [ln[len("## runtime."):] for ln in page.splitlines() if ln.startswith("## runtime.")] == runtime.__all__
    assert page.count("\n::: ") == len(runtime.__all__)


def test_the_tutorials_blocks_are_python_and_every_page_is_in_the_nav():
    import yaml
    nav = yaml.safe_load((ROOT / "mkdocs.yml").read_text())["nav"]
    files = set()

    def walk(x):
        if isinstance(x, str):
            files.add(x)
        elif isinstance(x, list):
            for y in x:
                walk(y)
        elif isinstance(x, dict):
            for y in x.values():
                walk(y)
    walk(nav)
    for name in docsite.TUTORIAL_PAGES:
        assert f"tutorials/{name}.md" in files
        blocks = docsite.python_blocks(ROOT / "docs" / "tutorials" / f"{name}.md")
        assert blocks, name
        for b in blocks:
            compile(b, name, "exec")
    for f in files:
        assert (ROOT / "docs" / f).exists() or f.startswith("reference/"), f


@pytest.mark.slow          # every tutorial (builds a planar plant, a URDF arm, exports, a sweep, a tuning)
def test_the_tutorials_run_and_the_site_builds_strict(tmp_path):
    """In a copy of docs/: the reference pages generated, every tutorial run (its asserts are
    the tutorial's claims; its figures written), then ``mkdocs build --strict``: no warning,
    no broken link, no missing reference or image."""
    docs = tmp_path / "docs"
    shutil.copytree(ROOT / "docs", docs, ignore=shutil.ignore_patterns("reference", "figures"))
    shutil.copytree(ROOT / "docs" / "experiments" / "figures", docs / "experiments" / "figures")
    docsite.pages(docs / "reference")
    docsite.tutorials(docs=docs)
    for name in docsite.TUTORIAL_PAGES:
        for img in (docs / "tutorials" / f"{name}.md").read_text().split("](figures/")[1:]:
            assert (docs / "tutorials" / "figures" / img.split(")")[0]).stat().st_size > 10_000
    docsite.build_site(docs, tmp_path / "site")
    assert (tmp_path / "site" / "index.html").exists()
    # each tutorial page shows what its blocks printed in this run, and links its script
    page = (tmp_path / "site" / "tutorials" / "planar-plant.html").read_text()
    printed = json.loads((docs / "tutorials" / "output" / "planar-plant.json").read_text())
    run_block = next(o for o in printed if "max |e| over the last second: " in o)
    assert "m_hat(10 s) = " in run_block
    assert html.escape(run_block.splitlines()[-1], quote=False) in page and "Running this tutorial" in page
    assert 'href="../scripts/planar-plant.py"' in page or 'href="scripts/planar-plant.py"' in page
    assert (tmp_path / "site" / "tutorials" / "scripts" / "planar-plant.py").exists()
    # an edit link on each written page (to its markdown), none on the generated reference
    links = docsite.repo_links()
    assert links.get("repo_url", "") + links["edit_uri"] + "concepts/algorithms.md" in \
        (tmp_path / "site" / "concepts" / "algorithms.html").read_text()
    assert "Edit this page" not in (tmp_path / "site" / "reference" / "cli.html").read_text()
    assert (tmp_path / "site" / "reference" / "python.html").read_text().count("simulate") > 3
    # offline and from file://: every script and stylesheet the pages load is the site's own
    import re
    external = re.compile(r"<(?:script[^>]*\ssrc|link[^>]*\shref)=\"(https?:)?//", re.I)
    pages = list((tmp_path / "site").rglob("*.html"))
    assert len(pages) > 20 and not [p for p in pages if external.search(p.read_text())]
    assert (tmp_path / "site" / "javascripts" / "mathjax" / "tex-mml-chtml.js").stat().st_size > 500_000
    assert list((tmp_path / "site" / "javascripts" / "mathjax" / "output" / "chtml" / "fonts" / "woff-v2").glob("*.woff"))
    # an equation renders in a real browser, from file:// with no network (.ci/run installs chromium)
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("chromium not installed (Debian: apt-get install chromium): the rendering check not run")
    dom = subprocess.run([chromium, "--headless=new", "--no-sandbox", "--disable-gpu",
                          "--proxy-server=127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND",
                          "--virtual-time-budget=8000", "--dump-dom",
                          (tmp_path / "site" / "concepts" / "algorithms.html").as_uri()],
                         capture_output=True, text=True, timeout=120).stdout
    assert dom.count("<mjx-container") > 50          # MathJax typeset the page's equations


def test_a_tutorials_file_blocks_are_written_its_outputs_shown_and_its_script_runs_the_same_steps(tmp_path):
    """The tutorial grammar: a titled block is a file written where it stands, Python blocks
    run in order and print under themselves on the page, the script does the same steps."""
    from actcrc import tutorial_pages
    page = tmp_path / "demo.md"
    page.write_text('# Demo\n\nText.\n\n```toml title="a.toml"\nx = 1\n```\n\n```python\n'
                    'from pathlib import Path\nprint(Path("a.toml").read_text().strip())\n```\n\n'
                    'More.\n\n```python\nprint("second", 2)\nimport sys; print("to stderr", file=sys.stderr)\n```\n')
    docsite.run_tutorial("demo", tmp_path / "work", tmp_path / "figs", tmp_path)
    outputs = json.loads((tmp_path / "output" / "demo.json").read_text())
    assert outputs == ["x = 1\n", "second 2\nto stderr\n"]
    shown = tutorial_pages.with_outputs(page.read_text(), outputs, "scripts/demo.py")
    assert shown.index("```text\nx = 1\n```") < shown.index("More.") < shown.index("second 2")
    assert "[scripts/demo.py](scripts/demo.py)" in shown.split("Text.")[0]
    script = tmp_path / "demo.py"
    script.write_text(tutorial_pages.script(page.read_text(), "demo"))
    (tmp_path / "run").mkdir()
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path / "run", capture_output=True, text=True)
    assert r.stdout == "x = 1\nsecond 2\n" and r.stderr == "to stderr\n"
    (tmp_path / "figures").mkdir(exist_ok=True)
    (tmp_path / "figures" / "made.png").write_bytes(b"png")
    page = "![made](figures/made.png)\n\n![skipped](figures/skipped.png)\n"
    kept = tutorial_pages.without_missing_figures(page, tmp_path)
    assert "![made](figures/made.png)" in kept and "figures/skipped.png" not in kept and "Figure not built here" in kept
    with pytest.raises(ValueError, match="a plain file name only"):
        tutorial_pages.steps('```toml title="../evil.toml"\nx = 1\n```\n')


def test_make_docs_skips_a_tutorial_whose_tool_is_missing_and_says_which_package(tmp_path, monkeypatch, capsys):
    """A machine without arm-none-eabi-gcc: the Cortex-M tutorial is skipped in one line naming
    the Debian packages (its figures kept from the last full build), nothing else is run."""
    import shutil as sh
    real = sh.which
    monkeypatch.setattr(docsite.shutil, "which", lambda t: None if t == "arm-none-eabi-gcc" else real(t))
    ran = []
    monkeypatch.setattr(docsite, "run_tutorial", lambda name, *a, **k: ran.append(name))
    monkeypatch.setattr(docsite, "headline_figure", lambda folder: None)
    monkeypatch.setattr(docsite, "write_scripts", lambda names, folder: [])
    docsite.tutorials(("planar-plant", "cortex-m"), docs=tmp_path)
    out = capsys.readouterr().out
    assert ran == ["planar-plant"]
    assert ("tutorial cortex-m skipped: arm-none-eabi-gcc not found (Debian: apt-get install "
            "gcc-arm-none-eabi libnewlib-arm-none-eabi)") in out


def test_a_failing_tutorial_step_shows_the_childs_error(tmp_path):
    """A tutorial block whose subprocess fails ends with the command and what the child said."""
    page = tmp_path / "broken.md"
    page.write_text("```python\nimport subprocess, sys\nsubprocess.run([sys.executable, '-c', "
                    "'import sys; sys.exit(\\'the compiler said no\\')'], check=True, capture_output=True, "
                    "text=True)\n```\n")
    with pytest.raises(SystemExit, match="(?s)broken, block 1: .* failed \\(exit 1\\):.*the compiler said no"):
        docsite.run_tutorial("broken", tmp_path / "work", tmp_path / "figs", tmp_path)


def test_the_public_functions_have_numpy_style_parameters_and_returns():
    """runtime.__all__'s functions: a Parameters and a Returns section (NumPy docstring style),
    naming only parameters the signature has."""
    import inspect
    import runtime
    for name in runtime.__all__:
        obj = getattr(runtime, name)
        if not inspect.isfunction(obj):
            continue
        doc = inspect.getdoc(obj)
        assert "Parameters\n----------" in doc and "Returns\n-------" in doc, name
        params = set(inspect.signature(obj).parameters)
        section = doc.split("Parameters\n----------\n")[1].split("\n\n")[0].split("Returns")[0]
        for line in section.splitlines():
            if line and not line.startswith(" "):
                for p in line.split(" : ")[0].split(", "):
                    assert p.lstrip("*") in params, (name, p)


def test_the_public_classes_document_their_parameters_or_attributes():
    """runtime.__all__'s classes (the errors and the warning aside): a NumPy Parameters or
    Attributes section."""
    import inspect
    import runtime
    for name in runtime.__all__:
        obj = getattr(runtime, name)
        if isinstance(obj, type) and not issubclass(obj, (Exception, Warning)):
            doc = inspect.getdoc(obj)
            assert "Parameters\n----------" in doc or "Attributes\n----------" in doc, name


@pytest.mark.slow                   # provokes each case: a few short runs
def test_the_troubleshooting_page_quotes_what_the_code_says_now():
    """Issue 46.6: the page is generated by provoking each refusal and warning, so a changed
    message changes the page; every case has its message and what to do."""
    from actcrc.troubleshooting import cases, page
    got = cases(docsite.TUTORIAL_TOOLS, docsite.skipped)
    assert len(got) >= 8 and all(msg and todo for _, msg, todo in got)
    by = {t: m for t, m, _ in got}
    assert "likely too large for this closed loop" in by["A step-size warning"]
    assert "does not observe the state" in by["A sensor set that cannot observe the state"]
    assert "exceeded the bound" in by["A run that stops"]
    assert "did you mean 'kappa'" in by["A misspelt key"]
    assert by["No cross compiler"] == docsite.skipped("cortex-m", *docsite.TUTORIAL_TOOLS["cortex-m"])
    text = page(docsite.TUTORIAL_TOOLS, docsite.skipped)
    assert text.startswith("# Troubleshooting") and str(ROOT) not in text


def test_the_sites_repository_links_follow_the_clones_remote(tmp_path):
    """origin on GitHub (https or ssh): its edit path on the current branch; no web remote: no
    repo_url (MkDocs takes web addresses only), the clone's docs folder as a file:// edit_uri."""
    def git(*a):
        subprocess.run(["git", "-C", str(tmp_path), *a], check=True, capture_output=True)
    git("init", "-q", "-b", "trunk")
    assert docsite.repo_links(tmp_path) == {"edit_uri": (tmp_path.resolve() / "docs").as_uri() + "/"}
    git("remote", "add", "origin", "git@github.com:someone/actcrc.git")
    assert docsite.repo_links(tmp_path) == {"repo_url": "https://github.com/someone/actcrc",
                                            "repo_name": "someone/actcrc", "edit_uri": "edit/trunk/docs/"}
    git("remote", "set-url", "origin", "https://gitlab.com/group/actcrc.git")
    assert docsite.repo_links(tmp_path)["edit_uri"] == "-/edit/trunk/docs/"


def test_the_pages_a_reader_sees_carry_no_acceptance_columns_or_work_item_names():
    """The README, the site's written pages, the benchmark page and the experiment report: no
    "target"/"met" columns or verdicts, no "issue N" (numbers mean nothing to a reader)."""
    import re
    pages = [ROOT / "README.md"] + [p for p in (ROOT / "docs").rglob("*.md") if "reference" not in p.parts]
    column = re.compile(r"^\|.*\|\s*(met|target[^|]*|within 5 %)\s*\|", re.I | re.M)
    verdict = re.compile(r"\b(Targets?: |target (under|at most|<=|>=))", re.I)
    work_item = re.compile(r"\bissues? [0-9]+\b", re.I)
    bad = [f"{p.relative_to(ROOT)}: {m.group(0)[:60]}" for p in pages
           for rx in (column, verdict, work_item) for m in rx.finditer(p.read_text())]
    assert bad == []

"""A tutorial page's grammar, its downloadable script and its captured output (``make docs``).

A tutorial is markdown whose fenced blocks are of two kinds, taken in page order:

- a ```` ```python ```` block runs (every block of a page in one namespace);
- a block with a file name, ```` ```toml title="pendulum.toml" ```` (any language), is a file
  the tutorial writes into its working folder where the block stands: TOML and URDF shown as
  TOML and URDF, not as strings inside Python.

``actcrc.docsite`` runs the blocks and saves what each Python block printed; this module is
also the site build's MkDocs hook (``hooks:`` in mkdocs.yml): under each Python block of a
tutorial it puts that output, and under the title a link to the page as one script."""
from __future__ import annotations

import json
import re
from pathlib import Path

# a fenced block: its language, an optional title="file name", its text
BLOCK = re.compile(r'^```(\w+)(?:[ \t]+title="([^"\n]+)")?[ \t]*\n(.*?)^```[ \t]*$', re.S | re.M)
OUTPUT_LINES = 40
HOW_TO_RUN = (
    "!!! note \"Running this tutorial\"\n"
    "    In the environment the project is installed in (`.venv/bin/python` of a clone after "
    "`make venv`, or the virtual environment you installed the wheel into), in an empty folder: "
    "the blocks write their files there, in order. The first run of a plant derives and compiles "
    "its library into `./generated` (seconds for a small plant, about half a minute for an arm); "
    "later runs reuse it. Under each block is what it printed when the documentation was built. "
    "The whole page as one script: [{script}]({script}).\n")          # a longer output is cut, and says so


def blocks(text: str) -> list[tuple[str, str | None, str]]:
    """The fenced blocks of a page's markdown: (language, file name or None, text), in order."""
    return [(m.group(1), m.group(2), m.group(3)) for m in BLOCK.finditer(text)]


def steps(text: str) -> list[tuple[str, str]]:
    """What a tutorial does, in order: ("file", name) with its text, or ("python", code)."""
    out = []
    for lang, title, body in blocks(text):
        if title:
            if "/" in title or "\\" in title or title.startswith("."):
                raise ValueError(f"a tutorial's file block names {title!r}: a plain file name only")
            out.append(("file:" + title, body))
        elif lang == "python":
            out.append(("python", body))
    return out


def _literal(text: str) -> str:
    if "'''" in text or "\\" in text:
        return repr(text)
    return "'''" + text + "'''"


def script(text: str, name: str) -> str:
    """The tutorial as one Python script: its file blocks written, its Python blocks run."""
    lines = [f'"""The tutorial "{name}" as one script (the documentation\'s tutorials/{name}.md):',
             'run it in an empty folder, in the environment the project is installed in."""',
             "from pathlib import Path", ""]
    for kind, body in steps(text):
        if kind == "python":
            lines += [body.rstrip("\n"), ""]
        else:
            lines += [f"Path({kind[5:]!r}).write_text({_literal(body)})", ""]
    return "\n".join(lines)


def _fenced(output: str) -> str:
    rows = output.rstrip("\n").splitlines()
    if len(rows) > OUTPUT_LINES:
        rows = rows[:OUTPUT_LINES] + [f"... ({len(rows) - OUTPUT_LINES} more lines)"]
    fence = "````" if any(r.startswith("```") for r in rows) else "```"
    return f"Output (the documentation build's run):\n\n{fence}text\n" + "\n".join(rows) + f"\n{fence}\n"


def with_outputs(text: str, outputs: list[str], script_name: str | None = None) -> str:
    """The page's markdown with each Python block's captured output under it (``outputs``: one
    string per Python block, in order) and, if given, a link to its script under the title."""
    pieces, at, k = [], 0, 0
    for m in BLOCK.finditer(text):
        pieces.append(text[at:m.end()])
        at = m.end()
        if m.group(1) == "python" and not m.group(2):
            if k < len(outputs) and outputs[k].strip():
                pieces.append("\n\n" + _fenced(outputs[k]))
            k += 1
    pieces.append(text[at:])
    page = "".join(pieces)
    if script_name:
        head, _, rest = page.partition("\n")
        page = f"{head}\n\n{HOW_TO_RUN.format(script=script_name)}\n{rest}"
    return page


_FIGURE = re.compile(r"^!\[([^\]]*)\]\((figures/[^)\s]+)\)[ \t]*$", re.M)


def without_missing_figures(text: str, folder: Path) -> str:
    """A tutorial's markdown with each figure its run has not made (a tutorial the build
    skipped on a machine without its tool, and no earlier full build) replaced by a note."""
    def one(m):
        if (folder / m.group(2)).exists():
            return m.group(0)
        return (f"!!! note \"Figure not built here\"\n    *{m.group(1)}*: this documentation build skipped "
                "the tutorial (its tool is not installed; `make docs` said which package brings it).")
    return _FIGURE.sub(one, text)


def on_page_markdown(markdown, page, config, files):
    """MkDocs hook: a tutorial's page with its outputs and its script's link; the generated
    reference pages without an edit link."""
    src = Path(page.file.src_uri)
    if src.parts[0] == "reference":        # generated from the code: no source page to edit
        page.edit_url = None
    if src.parent.as_posix() != "tutorials":
        return markdown
    folder = Path(config["docs_dir"]) / "tutorials"
    saved = folder / "output" / f"{src.stem}.json"
    outputs = json.loads(saved.read_text()) if saved.exists() else []
    script_file = folder / "scripts" / f"{src.stem}.py"
    return with_outputs(without_missing_figures(markdown, folder), outputs,
                        f"scripts/{src.stem}.py" if script_file.exists() else None)

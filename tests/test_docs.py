"""The docs cannot drift: every field of the scene format is documented in docs/scene-format.md,
and every relative link in README.md and docs/*.md leads to a file (and heading) that exists.

The scene's JSON Schema is generated from the pydantic models in tracer/scene.py (the source of
truth), so a field added there without a line in the reference fails here."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from service.api.scene_schema import scene_json_schema

ROOT = Path(__file__).resolve().parent.parent
SCENE_DOC = ROOT / "docs" / "scene-format.md"
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
CODE_SPAN = re.compile(r"(`+)(.+?)\1", re.S)
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.M)


def schema_names(schema) -> tuple[set[str], set[str]]:
    """(property names of every object, string values of every enum and const) in a schema."""
    props, values = set(), set()

    def walk(node):
        if isinstance(node, dict):
            if isinstance(node.get("properties"), dict):
                props.update(node["properties"])
            for v in node.get("enum", ()):
                if isinstance(v, str):
                    values.add(v)
            if isinstance(node.get("const"), str):
                values.add(node["const"])
            for v in node.values():
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)

    walk(schema)
    return props, values


def code_spans(markdown: str) -> set[str]:
    """Every inline code span's text, without surrounding quotes: `name` and `"name"` alike."""
    return {m.group(2).strip().strip('"') for m in CODE_SPAN.finditer(FENCE.sub("", markdown))}


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = CODE_SPAN.sub(lambda m: m.group(2), heading).lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    return {slug(h) for h in HEADING.findall(text)}


def relative_links(path: Path) -> list[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    text = CODE_SPAN.sub("", text)  # a link written as code is an example, not a link
    return [t for t in LINK.findall(text) if not re.match(r"^[a-z][a-z0-9+.-]*:", t, re.I)]


def test_walker_finds_nested_fields():
    """The walk reaches every level: top-level keys, nested objects and enum values."""
    props, values = schema_names(scene_json_schema())
    assert {"camera", "render", "russian_roulette", "stop_probability", "translate", "fresnel"} <= props
    assert {"sobol", "nee", "schlick", "throughput", "sphere", "mesh", "glass"} <= values
    spans = code_spans("a `name` and `\"sobol\"` but not\n```\n`hidden`\n```\n")
    assert spans == {"name", "sobol"}


def test_every_scene_field_is_documented():
    props, _ = schema_names(scene_json_schema())
    documented = code_spans(SCENE_DOC.read_text(encoding="utf-8"))
    missing = sorted(props - documented)
    assert not missing, f"scene fields not documented in docs/scene-format.md as `name`: {missing}"


def test_every_scene_value_is_documented():
    """Enum values (sampler, integrator, ...) and object/material types too."""
    _, values = schema_names(scene_json_schema())
    documented = code_spans(SCENE_DOC.read_text(encoding="utf-8"))
    missing = sorted(values - documented)
    assert not missing, f"scene values not documented in docs/scene-format.md as `value`: {missing}"


def test_ci_runs_the_readme_test_command():
    """.ci/run ends with the README's test command, word for word (the README's promise that
    its two commands are what CI runs)."""
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines() if line.strip()]
    command = ci[-1].strip()
    assert command.startswith("python3 -m venv .venv &&") and "pytest" in command
    blocks = BASH_BLOCK.findall((ROOT / "README.md").read_text(encoding="utf-8"))
    assert any(command in block.splitlines() for block in blocks), command


def test_slug_matches_github():
    assert slug("Choosing `--pass-flip`") == "choosing---pass-flip"
    assert slug("Defaults and the lecture's options") == "defaults-and-the-lectures-options"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(doc: Path):
    broken = []
    for target in relative_links(doc):
        file_part, _, anchor = target.partition("#")
        dest = (doc.parent / file_part).resolve() if file_part else doc
        if not dest.exists():
            broken.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target}: no heading #{anchor} in {dest.relative_to(ROOT)}")
    assert not broken, f"{doc.relative_to(ROOT)}: broken links: {broken}"


def test_every_setting_is_documented():
    """Every field of service.config.Settings appears in docs/api.md as its PAINTFARM_* variable."""
    from service.config import Settings
    documented = code_spans((ROOT / "docs" / "api.md").read_text(encoding="utf-8"))
    missing = sorted(f"PAINTFARM_{name.upper()}" for name in Settings.model_fields
                     if f"PAINTFARM_{name.upper()}" not in documented)
    assert not missing, f"settings not documented in docs/api.md as `PAINTFARM_NAME`: {missing}"


BASH_BLOCK = re.compile(r"^```(?:bash|sh)\n(.*?)^```", re.S | re.M)


def paintfarm_commands(markdown: str) -> list[list[str]]:
    """The arguments of every `paintfarm ...` command in the bash blocks of a page (continued
    lines joined, `&&` / `;` / `|` chains split, comments dropped)."""
    import shlex
    out = []
    for block in BASH_BLOCK.findall(markdown):
        for line in block.replace("\\\n", " ").splitlines():
            words = shlex.split(line, comments=True)
            command: list[str] = []
            for w in words + [";"]:
                if w in ("&&", "||", ";", "|"):
                    if command and Path(command[0]).name == "paintfarm":
                        out.append(command[1:])
                    command = []
                elif command or "=" not in w:  # skip VAR=value prefixes
                    command.append(w)
    return out


def test_paintfarm_commands_in_the_docs_parse():
    """Every `paintfarm` command the README and docs show uses options the CLI has."""
    from service.cli import build_parser
    commands = [(doc, c) for doc in DOCS for c in paintfarm_commands(doc.read_text(encoding="utf-8"))]
    assert len(commands) >= 5  # the README's set-up line alone has two
    bad = []
    for doc, argv in commands:
        try:
            build_parser().parse_args(argv)
        except SystemExit:
            bad.append(f"{doc.relative_to(ROOT)}: paintfarm {' '.join(argv)}")
    assert not bad, f"commands the CLI rejects: {bad}"


def test_command_extraction():
    text = ("```bash\n.venv/bin/pip install -e . && .venv/bin/paintfarm render -o x.png && "
            "paintfarm serve\nX=1 paintfarm bench \\\n  --json  # a comment\n```\n")
    assert paintfarm_commands(text) == [["render", "-o", "x.png"], ["serve"], ["bench", "--json"]]


JSON_BLOCK = re.compile(r"^```json\n(.*?)^```", re.S | re.M)


def test_example_scenes_are_valid():
    """The example scenes the README and the reference show are scenes the tracer accepts."""
    from tracer import parse_scene
    scenes = [(doc, block) for doc in (ROOT / "README.md", SCENE_DOC)
              for block in JSON_BLOCK.findall(doc.read_text(encoding="utf-8")) if '"objects"' in block]
    assert len(scenes) >= 2
    for doc, block in scenes:
        scene = parse_scene(block)
        assert scene.objects, f"{doc.name}: the example scene has no objects"

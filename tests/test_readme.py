"""The README opens with exactly two commands, and .ci/run runs the second (the test command).
The README is a user's page of at most 320 lines; every relative link in it and in docs/ resolves."""
import re
from pathlib import Path

ROOT = Path(__file__).parents[1]
FENCE = re.compile(r"^ {0,3}(```|~~~)")
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")


def test_readme_commands_and_ci():
    text = (ROOT / "README.md").read_text()
    block = text.split("```bash\n", 1)[1].split("```", 1)[0]
    commands = [s for s in block.splitlines() if s.strip()]
    assert len(commands) == 2
    assert commands[0].endswith("pdt demo") and "torch==2.13.0" in commands[0]
    assert "pytest" in commands[1]
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert commands[1] in ci, ".ci/run must call the README's test command verbatim"
    assert "set -euo pipefail" in ci


def test_readme_length():
    n = len((ROOT / "README.md").read_text().splitlines())
    assert n <= 320, f"README.md has {n} lines; move detail into docs/"


def _prose_lines(text):
    """The lines outside fenced code blocks, with inline code spans removed."""
    inside = False
    for line in text.splitlines():
        if FENCE.match(line):
            inside = not inside
            continue
        if not inside:
            yield re.sub(r"(`+).*?\1", "", line)


def _slug(heading):
    """GitHub's heading anchor: lowercase, punctuation other than '-' and ' ' dropped, spaces -> '-'."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link keeps its text
    text = re.sub(r"<[^>]+>", "", text).strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _anchors(path):
    anchors, seen = set(), {}
    inside = False
    for line in path.read_text().splitlines():
        if FENCE.match(line):
            inside = not inside
            continue
        m = re.match(r"^ {0,3}#{1,6}\s+(.*?)\s*#*\s*$", line)
        if inside or not m:
            continue
        slug = _slug(m.group(1))
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        anchors.add(slug if n == 0 else f"{slug}-{n}")
    return anchors


def _pages():
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def test_links_resolve():
    assert (ROOT / "docs").is_dir()
    bad = []
    for page in _pages():
        for line in _prose_lines(page.read_text()):
            for target in LINK.findall(line):
                if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http(s), mailto: not checked
                    continue
                path, _, anchor = target.partition("#")
                dest = (page.parent / path).resolve() if path else page
                where = f"{page.relative_to(ROOT)}: {target}"
                if not dest.exists():
                    bad.append(f"{where} (no such file)")
                elif ROOT.resolve() not in (dest, *dest.parents):
                    bad.append(f"{where} (outside the repository)")
                elif anchor and (dest.suffix != ".md" or anchor not in _anchors(dest)):
                    bad.append(f"{where} (no such anchor)")
    assert not bad, "broken links:\n" + "\n".join(bad)


def test_slug_rule():
    assert _slug("The fidelity guarantee (`--max-error`)") == "the-fidelity-guarantee---max-error"
    assert _slug("Map: paper concept -> code") == "map-paper-concept---code"
    assert _slug("The 8-mesh lists (`test-list.txt`, `train-list.txt`)") == "the-8-mesh-lists-test-listtxt-train-listtxt"

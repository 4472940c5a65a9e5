"""A plain clone (no ../shared beside it) runs the real-data tests too: none skips for want of data.

Real-data tests are parametrised over `real_data.roots(...)` (tests/fixtures always, ../shared/data when
present), so a missing shared folder removes cases but skips none. This counts the skips that
could still depend on the shared folder: skip markers and pytest.skip calls whose line names it."""
import re
from pathlib import Path

import real_data

TESTS = Path(__file__).parent
DATA_WORDS = re.compile(r"shared|SHARED|LOWPOLY|RIGS|GARMENTS|has_shared|\.\./shared|data not found")
SKIP = re.compile(r"skipif\(|pytest\.skip\(|importorskip\(")
# Skips allowed to stay: none. The findings about particular shared characters that no committed
# fixture shows (rigid parts, NaN weights, several skins, a scaled bind frame) are tested on tiny
# synthetic GLBs (tests/gltf_faults.py) instead.
KNOWN: set[str] = set()


def data_skips() -> set[str]:
    found = set()
    for path in sorted(TESTS.rglob("*.py")):
        if path.name == Path(__file__).name or real_data.FIXTURES in path.parents:
            continue
        for line in path.read_text().splitlines():
            if SKIP.search(line) and DATA_WORDS.search(line):
                found.add(f"{path.relative_to(TESTS)}: {line.strip()}")
    return found


def test_no_test_skips_for_want_of_shared_data():
    assert data_skips() <= KNOWN, "\n".join(sorted(data_skips() - KNOWN))


def test_the_fixtures_are_here_and_small():
    files = [p for p in real_data.FIXTURES.rglob("*") if p.is_file()]
    assert (real_data.FIXTURES / "README.md").is_file()
    assert all(p.stat().st_size < 100_000 for p in files), [p for p in files if p.stat().st_size >= 100_000]
    assert sum(p.stat().st_size for p in files) < 1_000_000
    for kind in ("lowpoly", "rigs"):
        rows = real_data.manifest(real_data.FIXTURES / kind)
        assert rows and all((real_data.FIXTURES / kind / r["file"]).is_file() for r in rows)
        assert all("CC0" in r["license"] for r in rows)

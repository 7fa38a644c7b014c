"""Help that helps: plain text, whole sentences, contracts that exist here, and a README that matches --help."""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from gcs import cli

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _subparsers(parser: argparse.ArgumentParser) -> argparse._SubParsersAction:
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))


def _every_parser():
    """(name, parser) of every command and experiment, fully registered."""
    top = cli.build_parser()
    out = [("gcs", top)]
    for name, p in _subparsers(top).choices.items():
        out.append((f"gcs {name}", p))
        sub = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
        for a in sub:
            out += [(f"gcs {name} {n}", q) for n, q in a.choices.items()]
    return out


def _top_help_lines() -> dict[str, str]:
    """command → its one line in ``gcs --help``, read from the real output."""
    out = subprocess.run([sys.executable, "-m", "gcs", "--help"], capture_output=True, text=True, cwd=ROOT,
                         timeout=60, env={"PYTHONPATH": str(ROOT), "COLUMNS": "200", "PATH": "/usr/bin:/bin"}).stdout
    lines, pending = {}, None
    for line in out.splitlines():
        m = re.match(r"^    (\w+)(?:\s{2,}(.+))?$", line)
        if m and m[1] in cli.COMMANDS:
            pending = None if m[2] else m[1]
            if m[2]:
                lines[m[1]] = m[2].strip()
        elif pending and line.startswith(" " * 6):
            lines[pending], pending = line.strip(), None
    return lines


def test_every_command_module_is_listed_with_the_help_it_registers():
    modules = sorted(p.stem for p in (ROOT / "gcs" / "commands").glob("*.py") if not p.stem.startswith("_"))
    assert sorted(cli.COMMANDS) == modules
    registered = {a.dest: a.help for a in _subparsers(cli.build_parser())._choices_actions}
    assert registered == cli.COMMANDS


def test_the_readme_command_table_matches_gcs_help():
    table = README[README.index("| command | what it does |"):]
    table = table[:table.index("\n\n")]
    rows = [r for r in table.splitlines()[2:]]
    readme = {}
    for row in rows:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", row)[1:-1]]
        command = cells[0].strip("`").replace("\\|", "|")
        name = command.split()[1]
        readme[name] = (command, cells[1])
    helps = _top_help_lines()
    assert list(readme) == list(cli.COMMANDS) == list(helps)
    for name, (command, what) in readme.items():
        assert what == helps[name], name
        flags = set(re.findall(r"--[a-z][a-z-]*", command))
        parser = _subparsers(cli.build_parser([name])).choices[name]
        if name == "experiment":
            parser = _subparsers(parser).choices["coverage"]
        known = set(parser._option_string_actions)
        assert flags <= known, (name, flags - known)


@pytest.mark.parametrize("name,parser", _every_parser(), ids=lambda x: x if isinstance(x, str) else "")
def test_help_is_plain_text_in_whole_sentences(name, parser):
    text = parser.format_help()
    assert "`" not in text, (name, [line for line in text.splitlines() if "`" in line])
    assert "DESIGN.md" not in text and ":func:" not in text and ":class:" not in text
    description = (parser.description or "").strip()
    assert not description.endswith((":", ",", ";")), name
    for a in parser._actions:
        assert not (a.help or "").rstrip().endswith((":", ",", ";")), (name, a.option_strings)


def test_the_contracts_cited_by_the_readme_and_the_help_are_in_the_repository():
    texts = README + "".join(p.format_help() for _, p in _every_parser())
    cited = set(re.findall(r"docs/[\w-]+\.md", texts))
    assert {"docs/site-input.md", "docs/output-files.md", "docs/exit-codes.md"} <= cited
    for doc in cited:
        assert (ROOT / doc).is_file(), doc
    assert "DESIGN.md" not in README


def test_every_manifest_field_is_described_in_docs_output_files(tmp_path):
    doc = (ROOT / "docs" / "output-files.md").read_text(encoding="utf-8")
    fields = set()
    for extra in ([], ["--endurance-s", "600"]):                      # one sortie, several sorties
        out = tmp_path / f"p{len(extra)}"
        assert cli.main(["plan", "--area", str(ROOT / "examples" / "paper_site.geojson"), "--out", str(out),
                         "--quiet", *extra]) == 0
        _walk(json.loads((out / "manifest.json").read_text()), "", fields)
    def described(path: str) -> bool:     # some tail of the path in backticks (`offset_m.east`), its head a row
        parts = path.split(".")
        tails = {".".join(parts[i:]) for i in range(len(parts))} | {".".join(parts[i:]).replace("[]", "")
                                                                    for i in range(len(parts))}
        return any(f"`{t}`" in doc for t in tails) and f"| `{parts[0].removesuffix('[]')}" in doc
    missing = sorted(f for f in fields if not described(f))
    assert not missing, f"describe these manifest fields in docs/output-files.md: {missing}"


def _walk(o, path, out):
    if isinstance(o, dict):
        for k, v in o.items():
            _walk(v, f"{path}.{k}" if path else k, out)
    elif isinstance(o, list) and o and isinstance(o[0], dict):
        _walk(o[0], path + "[]", out)
    else:
        out.add(path)


def test_help_and_version_import_none_of_the_pipeline():
    code = ("import sys, contextlib, io\n"
            "from gcs.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    for argv in (['--help'], ['--version'], ['plan', '--help']):\n"
            "        try: main(argv)\n"
            "        except SystemExit: pass\n"
            "heavy = sorted(m for m in ('numpy', 'scipy', 'numba', 'shapely', 'pyproj', 'sklearn', 'matplotlib',\n"
            "                           'pymavlink', 'mavsdk') if m in sys.modules)\n"
            "print(heavy)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert out.stdout.strip() == "[]", out.stderr

"""The repository names no absolute path of one machine.

Data the tests share with the team live in ``shared/`` beside the repository and are found
relative to it (``tests/reference.py``); a tracked file that names a machine's own location (a
user's home, a scratch or work directory, a drive letter, a shared folder by its absolute path)
works on that machine only. Every file that ``git ls-files`` lists is read as text (binary files
are skipped) and searched for such paths.

The patterns are built from pieces below, so this file does not contain what it looks for.
"""
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

_SL = "/"
# a path starts here: not inside a word, a URL, a relative path (``../x``, ``~/x``) or a path
# built on a variable (``$HOME/x``, ``${VENV}/x``, ``%(dir)s/x``)
_START = r"(?<![\w.~/$%}\\-])"
_NAME = r"[\w.-]+"
MACHINE_PATHS = {
    "a work directory": _START + _SL + "work" + _SL,
    "a user's home": _START + _SL + "home" + _SL + _NAME + _SL,
    "macOS user's home": _START + _SL + "Users" + _SL + _NAME + _SL,
    "root's home": _START + _SL + "root" + _SL,
    "a temporary directory as a data location": _START + _SL + "tmp" + _SL + r"[\w.$-]",
    "a Windows drive": r"(?<![\w\\])[A-Za-z]:" + r"(?:\\\\?|/)" + r"[\w.$~-]",
    "a file URL": "file:" + _SL * 3 + r"\w",
    # any absolute path with a ``shared`` folder in it, quoted or not (``../shared`` is relative)
    "an absolute path to a shared folder": _START + _SL + r"(?!\.\.?/)(?:" + _NAME + _SL + ")*"
                                           + "shared" + _SL,
}
_PATTERN = re.compile("|".join(f"(?P<p{i}>{p})" for i, p in enumerate(MACHINE_PATHS.values())))
_KINDS = list(MACHINE_PATHS)

#: files whose listed JSON records are not searched: logs of how a file was made, not paths that
#: anything reads. benchmarks/__main__.py records its own command line (``sys.argv``, which may
#: name the caller's --out) in the ``meta``/``options`` record of the results it writes.
EXEMPT_JSON_RECORDS = {
    "benchmarks/results.json": lambda r: r.get("case") == "meta" and r.get("metric") == "options",
}


def machine_paths(text):
    """``(kind, matched text, line number)`` of every machine path in ``text``."""
    found = []
    for m in _PATTERN.finditer(text):
        kind = _KINDS[int(m.lastgroup[1:])]
        line = text.count("\n", 0, m.start()) + 1
        found.append((kind, text[m.start():m.end() + 40].split("\n")[0], line))
    return found


def _tracked_files():
    if shutil.which("git") is None:
        pytest.skip("git is not available: cannot list the tracked files")
    if not (ROOT / ".git").exists():
        pytest.skip(f"{ROOT} is not a git checkout (no .git): cannot list the tracked files")
    out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True)
    if out.returncode != 0:
        pytest.skip(f"git ls-files failed in {ROOT}: {out.stderr.decode(errors='replace').strip()}")
    return [p for p in out.stdout.decode().split("\0") if p]


def searchable(rel, text):
    """``text`` of tracked file ``rel`` without its exempt records (``EXEMPT_JSON_RECORDS``)."""
    exempt = EXEMPT_JSON_RECORDS.get(rel)
    if exempt is None:
        return text
    try:
        records = json.loads(text)
    except ValueError:
        return text  # not the records the exemption is about: search all of it
    if not isinstance(records, list):
        return text
    return json.dumps([{**r, "value": "(exempt)"} if isinstance(r, dict) and exempt(r) else r
                       for r in records], indent=1)


def _text(rel):
    """The text of a tracked file (``None`` for a binary or a deleted file)."""
    try:
        data = (ROOT / rel).read_bytes()
    except (FileNotFoundError, IsADirectoryError):
        return None
    if b"\0" in data[:8192]:
        return None
    return searchable(rel, data.decode("utf-8", errors="replace"))


def test_no_tracked_file_names_an_absolute_path_of_a_machine():
    files = _tracked_files()
    bad = []
    searched = 0
    for rel in files:
        text = _text(rel)
        if text is None:
            continue
        searched += 1
        bad += [f"{rel}:{line}: {kind}: {snippet!r}" for kind, snippet, line in machine_paths(text)]
    assert searched > 0
    assert not bad, ("tracked files name absolute paths of a machine; name data relative to the "
                     "repository (shared data: ../shared/..., found by tests/reference.py):\n"
                     + "\n".join(bad))


# ---- the patterns: what they catch and what they leave alone ---------------------------------
_W, _H, _T, _S = _SL + "work" + _SL, _SL + "home" + _SL, _SL + "tmp" + _SL, "shared" + _SL
CAUGHT = [
    f'REF = "{_W}{_S}reference/msl/CoupledClutches/CoupledClutches.csv"',
    f"equation of the paper (``{_W}{_S}paper/two-speed-gearbox-paper.txt``)",
    f"data = '{_H}alice/{_S}reference/x.csv'",
    f"open('{_SL}root{_SL}data.csv')",
    f'"value": "--out {_T}bench/results.json"',
    f"np.loadtxt('{_T}x.csv')",
    f"``{_SL}Users{_SL}bob/models/a.mo``",
    "path = r'" + "C:" + "\\" + "Users" + "\\" + "x'",
    'path = "' + "D:" + "\\\\" + 'data"',
    "see " + "file:" + _SL * 3 + "opt/data",
    f'"{_SL}mnt/team/{_S}paper/p.txt"',
    f"`{_SL}{_S}reference/msl`",
]
LEFT_ALONE = [
    f"https://example.org{_W}{_S}x and https://github.com/a/b/tree/main{_T}x",
    f"``{_S}paper/two-speed-gearbox-paper.txt`` beside the repository",
    f"``../{_S}reference/msl/CoupledClutches`` and <repository>/../{_S}reference",
    "Q(96.06, 'ozf.in.s2'), 'ozf.in/s2', 'N.m/rad', 'rad/s', 'kg.m2', 'lb.in'",
    f"subprocess.run(cmd, stdout=open('{_SL}dev{_SL}null', 'w'))",
    f"$HOME{_W}x, ${{VENV}}{_T}x, ~{_W}x, %(dir)s{_T}x, tmp_path / 'out', .ci/venv/bin/python",
    f"files in {_T} are lost; a {_H}<user>/ folder",
    "a ratio 3:1, time 12:30, a dict {'a':1}, re.compile(r'(?:" + "\\\\" + "d+)')",
    f"jit_*.so, out{_SL}, opt{_SL}optimal_profile.json, d.json, docs/figures/upshift.png",
]


@pytest.mark.parametrize("text", CAUGHT)
def test_the_patterns_catch_a_machine_path(text):
    assert machine_paths(text), text


@pytest.mark.parametrize("text", LEFT_ALONE)
def test_the_patterns_leave_relative_paths_urls_and_units_alone(text):
    assert not machine_paths(text), (text, machine_paths(text))


def test_the_exemption_hides_only_the_benchmark_command_line():
    """Only the ``meta``/``options`` record of the benchmark results is exempt: a machine path in
    another record of that file, or the same record in another file, is still found."""
    records = [{"case": "meta", "metric": "options", "value": f"--out {_T}b/results.json"},
               {"case": "x", "metric": "note", "value": f"{_T}b/data.csv"}]
    text = json.dumps(records)
    assert len(machine_paths(searchable("benchmarks/other.json", text))) == 2
    found = machine_paths(searchable("benchmarks/results.json", text))
    assert [(kind, snippet[:len(_T) + 10]) for kind, snippet, _ in found] == \
        [("a temporary directory as a data location", f"{_T}b/data.csv")]


def test_every_package_folder_is_installed():
    """pyproject.toml lists the packages a wheel installs: every folder with an __init__.py
    under gearlib/, components/ and systems/ must be among them (an unlisted one is missing
    from a non-editable install)."""
    tomllib = pytest.importorskip("tomllib", reason="tomllib is in Python 3.11 and newer")
    root = Path(__file__).resolve().parent.parent
    config = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    dirs = {v: k for k, v in config["package-dir"].items()}
    found = set()
    for init in root.glob("*/**/__init__.py"):
        rel = init.parent.relative_to(root).as_posix()
        if rel.startswith((".", "build", "tests", "benchmarks", "docs")):
            continue
        top = next((d for d in sorted(dirs, key=len, reverse=True)
                    if rel == d or rel.startswith(d + "/")), None)
        if top is None:
            continue
        found.add(dirs[top] + rel[len(top):].replace("/", "."))
    assert found and found <= listed, sorted(found - listed)

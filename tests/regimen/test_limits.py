"""Inputs that could break the regimen loader: each refused within seconds, in one line naming the
file, exit 2, no traceback, nothing written -- through ``kickctl validate`` and ``kickctl train``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from kickctl.regimen import RegimenError, load, parse_set, regimen_from_text
from kickctl.regimen.load import source
from tests.support.paths import REGIMENS

#: A refusal taking longer than this is a regression (the alias bomb once ran for minutes); it is
#: well above a CLI start on a busy machine (about a second alone).
REFUSAL_SECONDS = 15

STAND = (REGIMENS / "stand-kick.yaml").read_text()


def _billion_laughs() -> str:
    """Nine lines, 9**9 (about 387 million) values once the aliases are expanded."""
    lines = ["a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for prev, name in zip("abcdefgh", "bcdefghi"):
        lines.append(f"{name}: &{name} [{', '.join([f'*{prev}'] * 9)}]")
    return "\n".join(lines) + "\n"


def _deep_through_aliases() -> str:
    """Each line 60 levels deep around an alias of the line before: 31 * 60 levels expanded."""
    lines = ["a0: &a0 " + "[" * 60 + "1" + "]" * 60]
    lines += [f"a{i}: &a{i} " + "[" * 60 + f"*a{i - 1}" + "]" * 60 for i in range(1, 31)]
    return "\n".join(lines) + "\n"


def _write(text: str):
    return lambda path: path.write_text(text)


def _large(path: Path) -> None:
    with path.open("wb") as f:  # 64 MiB, sparse: only the first line is written
        f.write(b"task: stand\n")
        f.truncate(64 << 20)


# name -> (how to make it, what its one line says after the file's name)
HOSTILE = {
    "alias-bomb.yaml": (_write(_billion_laughs()), ":6:8: more than 100,000 nodes once aliases are expanded"),
    "alias-cycle.yaml": (_write("task: &a [stand, *a]\n"), ":1:18: alias *a is inside the node it names"),
    "nested-brackets.yaml": (_write("task: " + "[" * 20_000 + "]" * 20_000 + "\n"),
                             ":1:106: mappings and lists nested deeper than 100 levels"),
    "nested-aliases.yaml": (_write(_deep_through_aliases()), ":2:69: mappings and lists nested deeper than 100"),
    "extends-cycle.yaml": (_write("extends: extends-cycle.yaml\nbudget: 200\n"),
                           ":1:10 extends: extends cycle: extends-cycle.yaml is already being read"),
    "python-object.yaml": (_write("task: stand\nstages: !!python/object/apply:os.system [touch x]\n"),
                           ":2:9 stages: tag 'tag:yaml.org,2002:python/object/apply:os.system' is not allowed"),
    "python-name.yaml": (_write("task: !!python/name:os.system\n"),
                         ":1:7: not valid YAML: could not determine a constructor for the tag"),
    "folder.yaml": (Path.mkdir, ": regimen path is a directory, not a file"),
    "large.yaml": (_large, ": regimen file {path} is larger than 1 MiB"),
    "latin-1.yaml": (lambda p: p.write_bytes("task: stand\ndescription: caf\xe9\n".encode("latin-1")),
                     ": cannot read regimen file {path}: 'utf-8' codec can't decode byte 0xe9"),
    "empty.yaml": (_write(""), ":1:1: the file is empty"),
}


def _snapshot(folder: Path) -> dict:
    return {str(p): (p.is_dir(), p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*")}


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_a_hostile_or_broken_regimen_is_refused_quickly_in_one_line(tmp_path, name):
    make, message = HOSTILE[name]
    path = tmp_path / "in" / name
    path.parent.mkdir()
    make(path)
    before = _snapshot(tmp_path)
    commands = {"validate": ["validate", path],
                "train": ["train", path, "--backend", "analytic", "--out", tmp_path / "runs"]}
    # both at once (two cores): the test costs one CLI start, not two
    procs = {cmd: subprocess.Popen([sys.executable, "-m", "kickctl.cli", *map(str, args)], cwd=tmp_path,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for cmd, args in commands.items()}
    try:
        for cmd, proc in procs.items():
            try:
                stdout, stderr = proc.communicate(timeout=REFUSAL_SECONDS)
            except subprocess.TimeoutExpired:
                pytest.fail(f"kickctl {cmd} {name}: still running after {REFUSAL_SECONDS} s")
            assert (proc.returncode, stdout) == (2, ""), (cmd, proc.returncode, stdout, stderr)
            assert stderr.splitlines() == [stderr.strip()] and "Traceback" not in stderr, (cmd, stderr)
            want = f"{path}{message.format(path=path)}"
            assert stderr.startswith(want), (cmd, want, stderr)
    finally:
        for proc in procs.values():
            proc.kill()
            proc.wait()
    assert _snapshot(tmp_path) == before  # no run folder, the input untouched


def test_a_hostile_set_value_is_refused_like_a_file():
    bomb = "[&a [1, 1, 1, 1, 1, 1, 1, 1, 1]" + "".join(
        f", &{n} [{', '.join([f'*{p}'] * 9)}]" for p, n in zip("abcdefgh", "bcdefghi")) + "]"
    for value, message in ((bomb, "more than 100,000 nodes"),
                           ("[" * 5000 + "]" * 5000, "mappings and lists nested deeper than 100"),
                           ("&a [1, *a]", "alias *a is inside the node it names")):
        with pytest.raises(RegimenError) as exc:
            parse_set(f"description={value}")
        assert str(exc.value).startswith(f"--set description: {message}")


# -- the limits against brute force: compose the document, walk it with aliases expanded --------

def _expanded(node: yaml.Node, memo: dict | None = None) -> tuple[int, int]:
    """(nodes, levels of mappings and lists) of a composed node, each alias counted again.

    The composer makes an alias the very node its anchor names, so a node met
    again is counted again (remembered by identity rather than walked anew).
    """
    memo = {} if memo is None else memo
    if id(node) not in memo:
        if isinstance(node, yaml.ScalarNode):
            memo[id(node)] = (1, 0)
        else:
            children = [c for pair in node.value for c in pair] if isinstance(node, yaml.MappingNode) else node.value
            sizes = [_expanded(c, memo) for c in children]
            memo[id(node)] = (1 + sum(n for n, _ in sizes), 1 + max((d for _, d in sizes), default=0))
    return memo[id(node)]


#: libyaml's composer where PyYAML has it (faster; the loader's too, but what is checked is the loader's count
#: of the event stream, here held to a walk of the composed tree)
_COMPOSER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def _random_document(rng: np.random.Generator) -> str:
    """A flow mapping of random lists and mappings, some anchored, some aliases of finished anchors."""
    done: list[str] = []
    deepest = int(rng.integers(1, 8))

    def value(level: int) -> str:
        r = rng.random()
        if done and r < 0.25:
            return f"*{done[int(rng.integers(len(done)))]}"
        if level > deepest or r < 0.4:
            return str(int(rng.integers(100)))
        anchor = f"n{len(done)}_{int(rng.integers(1 << 30))}" if rng.random() < 0.5 else None
        items = [value(level + 1) for _ in range(int(rng.integers(0, 7)))]
        body = ("[" + ", ".join(items) + "]" if rng.random() < 0.5
                else "{" + ", ".join(f"k{j}: {v}" for j, v in enumerate(items)) + "}")
        if anchor is None:
            return body
        done.append(anchor)
        return f"&{anchor} {body}"

    return "{" + ", ".join(f"top{j}: {value(1)}" for j in range(int(rng.integers(1, 5)))) + "}"


def test_the_limits_count_what_the_expanded_document_holds(monkeypatch):
    monkeypatch.setattr(load, "MAX_NODES", 60)
    monkeypatch.setattr(load, "MAX_DEPTH", 5)
    rng = np.random.default_rng(3)
    outcomes = set()
    for _ in range(400):
        text = _random_document(rng)
        nodes, levels = _expanded(yaml.compose(text, Loader=_COMPOSER))
        with pytest.raises(RegimenError) as exc:
            regimen_from_text(text)  # (never a valid regimen: only which error it is matters)
        message = str(exc.value)
        too_big = "more than 60 nodes" in message or "nested deeper than 5 levels" in message
        assert too_big == (nodes > 60 or levels > 5), (text, nodes, levels, message)
        outcomes.add((nodes > 60, levels > 5))
    assert outcomes == {(False, False), (True, False), (False, True), (True, True)}


def test_the_limits_are_far_above_a_real_regimen():
    for text in (STAND, (REGIMENS / "paper-4stage.yaml").read_text()):
        nodes, levels = _expanded(yaml.compose(text, Loader=yaml.SafeLoader))
        assert nodes * 100 < load.MAX_NODES and levels * 10 < load.MAX_DEPTH
        assert len(text.encode()) * 100 < load.MAX_FILE_BYTES


def test_a_file_at_the_size_limit_is_read(tmp_path):
    path = tmp_path / "r.yaml"
    path.write_text(STAND + "#" * (load.MAX_FILE_BYTES - len(STAND.encode()) - 1) + "\n")
    assert os.path.getsize(path) == load.MAX_FILE_BYTES
    assert load.load_regimen(path).task == "stand"


# -- libyaml's parser, where PyYAML has it, reads what PyYAML's own reads ------------------------------------

_WITH_LIBYAML = pytest.mark.skipif(source._CLoader is None, reason="PyYAML was built without libyaml")

def _tree(node) -> tuple:
    """A parsed regimen's every value with the file position of it (and of its key) as plain data."""
    def walk(n):
        v = n.value
        inner = ({k: walk(c) for k, c in v.items()} if isinstance(v, dict)
                 else [walk(c) for c in v] if isinstance(v, list) else v)
        key = None if n.key_source is None else (n.key_source.line, n.key_source.col)
        return inner, (n.source.line, n.source.col), key
    return walk(node)


@_WITH_LIBYAML
def test_libyaml_reads_every_regimen_as_pyyaml_does_to_the_column():
    files = sorted({*REGIMENS.glob("*.yaml"), *(REGIMENS.parent / "tests").rglob("*.yaml")})
    assert len(files) > 40
    for path in files:
        text = path.read_text()
        try:
            want = _tree(source._parsed(text, path.name, source._Loader))
        except RegimenError:
            continue  # refused files are read by PyYAML's parser alone (below)
        assert _tree(source._parsed(text, path.name, source._CLoader)) == want, path


@_WITH_LIBYAML
def test_a_refused_document_gets_pyyamls_message_and_position():
    rng = np.random.default_rng(11)
    broken = ["task: [stand\n", "a: 1\n b: 2\n", "task: stand\ntask: rolling\n", "x: !!python/name:os.system\n",
              "a: *nowhere\n", "\tbudget: 3\n", "k: 'open\n"]
    for _ in range(60):  # random documents cut short: unclosed brackets at random places
        text = _random_document(rng)
        broken.append("budget: " + text[: int(rng.integers(1, len(text)))])
    for text in broken:
        try:
            source._parsed(text, "f.yaml", source._Loader)
            continue   # (a cut that is still YAML)
        except RegimenError as e:
            want = str(e)
        with pytest.raises(RegimenError) as got:
            regimen_from_text(text, "f.yaml")
        assert str(got.value) == want, text


#: about the seconds this file takes on one worker of the full suite on the 2-core machine (at the end, out of
#: the way of the imports): tests/conftest.py runs the costliest files first
pytestmark = pytest.mark.cost(14)

"""``kickctl study list`` and ``kickctl study run NAME``: the reports of docs/, regenerated from an
installed kickctl by the studies of :mod:`kickctl.studies`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from kickctl.cli.common import CliError, _errors, _out, _say, app

study_app = typer.Typer(no_args_is_help=True, help="The studies behind the reports in docs/: list them, run one.")
app.add_typer(study_app, name="study")


@study_app.command("list")
def study_list() -> None:
    """Every study: its name, the docs/ file it writes, what it measures."""
    from kickctl import studies

    mods = [studies.get(n) for n in studies.names()]
    width = max(len(m.NAME) for m in mods)
    doc_width = max(len(m.DOC) for m in mods)
    for m in mods:
        _out(f"{m.NAME:<{width}}  {m.DOC:<{doc_width}}  {m.describe()}")


def _options(study, items: list[str]) -> dict:
    """``--option KEY=VALUE`` items as the study's keyword arguments (VALUE read as YAML)."""
    import yaml

    from kickctl import studies

    known = studies.options_of(study)
    got = {}
    for item in items:
        key, eq, text = item.partition("=")
        if not eq:
            raise CliError(f"--option {item!r}: expected KEY=VALUE")
        if key not in known:
            raise CliError(f"--option {key}: study {study.NAME} has no such option (expected one of: "
                           f"{', '.join(known) or 'none'})")
        try:
            got[key] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise CliError(f"--option {key}={text}: not a YAML value") from None
    return got


@study_app.command("run")
def study_run(
    name: Annotated[str, typer.Argument(help="The study (kickctl study list).")],
    out: Annotated[Path, typer.Option("-o", "--out", help="Folder of the study's runs (made, or reused when their "
                                                          "fingerprint matches).")],
    jobs: Annotated[int, typer.Option("-j", "--jobs", help="Episodes trained in parallel.")] = 2,
    doc: Annotated[Optional[Path], typer.Option("--doc", help="Markdown file to write (default: OUT/<its docs/ "
                                                              "file name>).")] = None,
    option: Annotated[Optional[List[str]], typer.Option("--option", metavar="KEY=VALUE",
                                                        help="One of the study's own options (seed, episodes, "
                                                             "...), VALUE as YAML; repeatable.")] = None,
) -> None:
    """Run a study (or reuse its runs) and write its report."""
    from kickctl import studies

    with _errors():
        try:
            study = studies.get(name)
        except studies.UnknownStudy as e:
            raise CliError(str(e)) from None
        if jobs < 1:
            raise CliError(f"--jobs must be >= 1 (got {jobs})")
        options = _options(study, list(option or []))
        path = study.run(out, jobs=jobs, doc=doc, log=_say, **options)   # FingerprintMismatch: a RunError, exit 2
        _out(f"wrote {path}")

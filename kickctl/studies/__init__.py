"""The studies behind the reports in docs/: one module (or package) per report, each with its template, run by name.

``kickctl study list`` names them; ``kickctl study run NAME --out DIR [--jobs N] [--doc PATH]``
regenerates one from an installed kickctl (its templates are package data, its regimens the ones
shipped in ``kickctl/regimens``). Every study module has the same interface:

``NAME``
    The name it is run by (the key of :data:`REGISTRY`).
``DOC``
    The file of docs/ it writes (``"stopping.md"``); written to ``OUT/DOC`` unless ``doc=`` says where.
``describe()``
    One line: what the study measures.
``run(out, *, jobs=2, doc=None, log=None, **options) -> Path``
    Runs its sweeps, or reuses or continues them by :func:`kickctl.study.run_study`'s one rule (only
    when the fingerprint of the resolved cells matches; otherwise it refuses, naming each
    difference), renders its template and returns the path of the Markdown it wrote. ``options``
    are the study's own keyword arguments (``seed``, ``episodes``, ...; ``kickctl study run
    --option KEY=VALUE``), each with the default the report in docs/ was made with.

A report rendered twice from the same runs is the same byte for byte: it is stamped with the time
its runs finished (:func:`kickctl.study.common.stamp`), not with the time of rendering.
"""

from __future__ import annotations

import importlib
import inspect
from pathlib import Path
from types import ModuleType

__all__ = ["REGISTRY", "TEMPLATES", "names", "get", "options_of", "UnknownStudy"]

#: The study modules by name (``NAME``), each ``kickctl.studies.<module>``.
REGISTRY: dict[str, str] = {
    "paper": "kickctl.studies.paper",
    "peers": "kickctl.studies.peers",
    "peers-tuning": "kickctl.studies.peers_tuning",
    "dimension": "kickctl.studies.dimension",
    "decomposition": "kickctl.studies.decomposition",
    "gp-sample-efficiency": "kickctl.studies.gp_sample_efficiency",
    "stopping": "kickctl.studies.stopping",
    "informative": "kickctl.studies.informative",
    "worst-case": "kickctl.studies.worst_case",
    "transfer": "kickctl.studies.transfer",
    "rl-peers": "kickctl.studies.rl_peers",
    "every-kick": "kickctl.studies.every_kick",
}

#: The studies' templates (package data).
TEMPLATES = Path(__file__).resolve().parent / "templates"


class UnknownStudy(KeyError):
    """No study of that name; the message lists the names there are."""

    def __str__(self) -> str:
        return str(self.args[0])


def names() -> list[str]:
    """The names of the studies, in :data:`REGISTRY`'s order."""
    return list(REGISTRY)


def get(name: str) -> ModuleType:
    """The study module registered as ``name`` (:class:`UnknownStudy` names the ones there are)."""
    if name not in REGISTRY:
        raise UnknownStudy(f"no study {name!r} (expected one of: {', '.join(names())})")
    return importlib.import_module(REGISTRY[name])


def options_of(study: ModuleType) -> dict[str, object]:
    """The study's own options (its ``run``'s keyword arguments besides ``out``, ``jobs``, ``doc``,
    ``log``), each with its default."""
    params = inspect.signature(study.run).parameters
    return {k: p.default for k, p in params.items()
            if k not in ("out", "jobs", "doc", "log") and p.kind is inspect.Parameter.KEYWORD_ONLY}

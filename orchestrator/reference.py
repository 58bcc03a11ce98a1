"""The documentation's reference pages, made from the code when the site is built (``docs/hooks.py``): every case
key from the case's pydantic models, every command and option from the typer app, every verification from its
registry. Nothing on them is copied by hand, so they cannot go stale.
"""

from __future__ import annotations

import types
import typing
from collections.abc import Callable, Iterator

import annotated_types
import typer
from pydantic import BaseModel
from pydantic.fields import FieldInfo

from orchestrator.case.config import Case
from orchestrator.case.sections import unit_of

BOUNDS = {annotated_types.Gt: ">", annotated_types.Ge: "≥", annotated_types.Lt: "<", annotated_types.Le: "≤"}


def _cell(text: object) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _table(heads: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(heads) + " |", "|" + " --- |" * len(heads),
            *("| " + " | ".join(_cell(c) for c in row) + " |" for row in rows)]


def _bounds(metadata: list[object]) -> list[str]:
    out = []
    for item in metadata:
        for kind, sign in BOUNDS.items():
            if isinstance(item, kind):
                value = getattr(item, next(iter(kind.__dataclass_fields__)))
                out.append(f"{sign} {value:g}" if isinstance(value, float) else f"{sign} {value}")
        if isinstance(item, annotated_types.MinLen):
            out.append(f"at least {item.min_length} items")
        if isinstance(item, annotated_types.MaxLen):
            out.append(f"at most {item.max_length} " + ("items" if out else "characters"))
    return out


def _type(annotation: object) -> tuple[str, list[str]]:
    """A case key's type in words, and the bounds its annotation carries."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is typing.Annotated:
        kind, bounds = _type(args[0])
        metadata = [m for a in args[1:] for m in (a.metadata if isinstance(a, FieldInfo) else [a])]
        return kind, [*bounds, *_bounds(metadata)]
    if origin in (typing.Union, types.UnionType):
        parts = [_type(a) for a in args if a is not type(None)]
        return " or ".join(p[0] for p in parts), [b for p in parts for b in p[1]]
    if origin is typing.Literal:
        return ("one of " if len(args) > 1 else "") + ", ".join(f"`{a}`" for a in args), []
    if origin is list:
        kind, bounds = _type(args[0])
        return f"list of {kind}", bounds
    names = {float: "number", int: "integer", bool: "true or false", str: "text"}
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return f"table ({annotation.__name__})", []
    return names.get(annotation, str(annotation)), []  # type: ignore[call-overload]


def _default(field: FieldInfo) -> str:
    if field.is_required():
        extra = field.json_schema_extra if isinstance(field.json_schema_extra, dict) else {}
        return f"`{extra['default']}`" if "default" in extra else "required"
    value = field.get_default(call_default_factory=True)
    if value is None or value == []:
        return "none"
    if value == "":
        return '`""`'
    return f"`{str(value).lower() if isinstance(value, bool) else value}`"


def _models(model: type[BaseModel], prefix: str) -> Iterator[tuple[str, type[BaseModel]]]:
    """``model`` and every table nested in it (a section, an optional one, a list of tables), with its dotted name
    (``[]``: each item of a list)."""
    yield prefix, model
    for name, field in model.model_fields.items():
        listed = typing.get_origin(field.annotation) is list
        members = typing.get_args(field.annotation) if listed or typing.get_origin(field.annotation) in (
            typing.Union, types.UnionType) else (field.annotation,)
        for inner in members:
            if isinstance(inner, type) and issubclass(inner, BaseModel):
                yield from _models(inner, f"{prefix}{name}{'[]' if listed else ''}.")


def case_keys_page() -> str:
    """Every key of a case file, table by table: type, default, bounds, unit and description."""
    parts = ["# Case-file keys", "",
             "Every key of a case file (`case.toml`), from the case's models (`orchestrator.case.sections`, "
             "`orchestrator.case.config`). `auto`: the case works the value out from its waves and writes the number "
             "into the run's `resolved.json`. Rules that involve several keys (the mound in the flume, the breaking "
             "limit, the wave's loss before the mound, the DEM step, the cost limits) are checked too, before anything "
             "runs; `vofdem validate CASE` applies them all. How to write a case: [Case files](../guide/cases.md)."]
    for prefix, model in _models(Case, ""):
        rows = []
        for name, field in model.model_fields.items():
            kind, bounds = _type(field.annotation)
            bounds = list(dict.fromkeys([*bounds, *_bounds(field.metadata)]))
            if kind.startswith("table") or kind.startswith("list of table"):
                continue
            key = f"{prefix}{name}"
            rows.append([f"`{key}`", kind, _default(field), ", ".join(bounds) or "–",
                         unit_of(key.replace("[]", "")), field.description or ""])
        table = prefix.rstrip(".")
        title = "top level" if not prefix else f"each item of `{table[:-2]}`" if table.endswith("[]") else f"[{table}]"
        doc = (model.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ") if prefix else ""
        parts += ["", f"## {title}", "", *([" ".join(doc.split()), ""] if doc else []),
                  *_table(["key", "type", "default", "bounds", "unit", "description"], rows)]
    return "\n".join(parts) + "\n"


def _option_cells(param: typing.Any, context: typer.Context) -> list[str]:
    """A command's argument or option as its ``--help`` shows it: its names and type, its help and default."""
    names, what = param.get_help_record(context)
    return [f"`{names}`", what]


def cli_page() -> str:
    """Every command of ``vofdem`` with its arguments and options, from the typer app."""
    from orchestrator.cli import app

    group: typing.Any = typer.main.get_command(app)
    root = typer.Context(group, info_name="vofdem")
    parts = ["# Commands", "", f"{group.help} Every command and option, from the command line itself "
             "(`vofdem COMMAND --help` prints the same). Exit status 2: a mistake in the input, named; 1: a solver "
             "failed, a disk is full, or a verification missed its bound; no command prints a traceback."]
    for name, command in group.commands.items():
        context = typer.Context(command, info_name=name, parent=root)
        usage = " ".join(command.collect_usage_pieces(context))
        parts += ["", f"## `vofdem {name}`", "", f"```\nvofdem {name} {usage}\n```", "",
                  " ".join((command.help or "").split()), "",
                  *_table(["argument or option", "what"],
                          [_option_cells(p, context) for p in command.params if p.name != "help"])]
    return "\n".join(parts) + "\n"


def verifications_page() -> str:
    """Every verification of ``vofdem verify``, from its registry: what it is checked against, its bound, its case."""
    from orchestrator.verify import ABOUT, registry

    checks = registry()
    parts = ["# Verifications", "",
             "Every verification of `vofdem verify NAME`, from its registry (`orchestrator.verify`). The results, "
             "stamped with the machine, date and commit of their last run, are on the "
             "[validation page](../validation.md)."]
    for name, check in checks.items():
        about = ABOUT[name]
        parts += ["", f"## `{name}`", "", about.against[0].upper() + about.against[1:] + ".", "",
                  f"- bound: {about.bound}", f"- case: {about.case}",
                  f"- runs in: {'hours (left out by `vofdem verify all --quick`)' if about.slow else 'minutes'}",
                  f"- code: `{check.__module__}.{check.__name__}`"]
    return "\n".join(parts) + "\n"


def metrics_page() -> str:
    """Every metric of a run's report with its unit and meaning (orchestrator.post.definitions)."""
    from orchestrator.post.definitions import METRICS
    from orchestrator.post.page import HEADLINE

    parts = ["# Metrics", "",
             "Every metric of a run's report (`report/metrics.json`, `metrics.csv` and the last table of "
             "`report.html`), from the one table of their definitions (`orchestrator.post.definitions`). Each row of "
             "the report is a variant and stage, cumulative from the incipient mound (stage 0); `NAME_increment` is "
             "NAME over that stage alone. The equations M1-M5 are those of `orchestrator.post.postprocessing`. The "
             "report's headline table shows " + ", ".join(f"`{c.key}`" for c in HEADLINE) + ".", "",
             *_table(["metric", "unit", "meaning"], [[f"`{k}`", m.unit, m.meaning] for k, m in METRICS.items()])]
    return "\n".join(parts) + "\n"


PAGES: dict[str, Callable[[], str]] = {"reference/case-keys.md": case_keys_page, "reference/cli.md": cli_page,
                                       "reference/verifications.md": verifications_page,
                                       "reference/metrics.md": metrics_page}
"""The generated pages, by their path in the site."""

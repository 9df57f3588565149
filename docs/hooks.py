"""MkDocs hook: the problem-file reference is generated from the code's own schema (``problem.SCHEMA``) and
symbol table (``parameters.SYMBOLS``), so that it cannot drift from what softstart reads."""

from softstart.parameters import SYMBOLS
from softstart.problem import REQUIRED, SCHEMA

PLACEHOLDER = "<!-- problem-file keys: generated -->"
SECTION_TEXT = {"laws": "the laws that `compare` and `run` show, with their options (see compare)",
                "scenarios": "uncertain parameters per key, nominal first (see robust)",
                "fit": "records, unknowns, bounds and noise of a calibration (see fit)",
                "name": "the results folder's name (default: the file's stem)",
                "description": "free text"}


def _default(field) -> str:
    if field.default is REQUIRED:
        return "**required**"
    if field.default is None:
        return "-"
    return f"`{field.default}`"


def _expected(field) -> str:
    if field.kind == "choice":
        return "one of " + ", ".join(f"`{c}`" for c in field.choices)
    if field.kind == "int":
        return field.check.words
    if field.kind == "tension":
        return f"{field.check.words} [N], or `holding` (the holding tension S_st)"
    if field.kind == "loads":
        return f"a mapping of loads (`rope_tension_N`, `boom_force_N`, `drive_torque_Nm`) to {field.check.words}"
    if field.kind == "str":
        return "text"
    return field.check.words


def table() -> str:
    meaning = {key: (sym, unit, text) for sym, key, unit, text in SYMBOLS.values()}
    rows = ["| key | expected | default | symbol | unit | meaning |", "|---|---|---|---|---|---|"]
    for section, spec in SCHEMA.items():
        if not isinstance(spec, dict):
            rows.append(f"| `{section}` | {SECTION_TEXT.get(section, '')} | {_default(spec)} | | | |")
            continue
        for key, field in spec.items():
            path = f"{section}.{key}"
            sym, unit, text = meaning.get(path, ("", "", ""))
            rows.append(f"| `{path}` | {_expected(field)} | {_default(field)} | {sym} | {unit} | {text} |")
    return "\n".join(rows)


def on_page_markdown(markdown, page, config, files):
    if PLACEHOLDER in markdown:
        return markdown.replace(PLACEHOLDER, table())
    return markdown

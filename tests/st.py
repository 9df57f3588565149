"""A small interpreter of IEC 61131-3 structured text: the subset a function block of softstart's uses
(VAR_INPUT, VAR_OUTPUT, VAR, VAR CONSTANT with initial values; assignments, IF / ELSIF / ELSE / END_IF, RETURN;
AND, OR, NOT, comparisons, + - * /, MIN, MAX, ABS; BOOL and LREAL), written from the standard and sharing no
code with softstart. A block keeps its variables between calls, as a PLC's instance does.

Usage: ``fb = FunctionBlock(text); out = fb(enable=True, tension_N=..., drum_speed_rad_s=...)``.
"""

from __future__ import annotations

import re

SECTIONS = ("VAR_INPUT", "VAR_OUTPUT", "VAR CONSTANT", "VAR")
TOKEN = re.compile(r"\s*(:=|<=|>=|<>|[A-Za-z_][A-Za-z_0-9]*|[0-9]+\.[0-9]*(?:[eE][-+]?[0-9]+)?|[0-9]+(?:[eE][-+]?[0-9]+)?"
                   r"|[-+*/()<>=,;])")
WORDS = {"AND": "and", "OR": "or", "NOT": "not", "TRUE": "True", "FALSE": "False", "MIN": "min", "MAX": "max",
         "ABS": "abs", "<>": "!=", "=": "=="}


def _strip_comments(text: str) -> str:
    return re.sub(r"\(\*.*?\*\)", " ", text, flags=re.S)


def _expression(src: str, names: set) -> str:
    """The Python of an ST expression; every variable read from the block's namespace."""
    out, pos = [], 0
    src = src.strip()
    while pos < len(src):
        m = TOKEN.match(src, pos)
        if not m:
            raise SyntaxError(f"structured text: cannot read {src[pos:]!r}")
        tok, pos = m.group(1), m.end()
        if tok in WORDS:
            out.append(WORDS[tok])
        elif tok[0].isalpha() or tok[0] == "_":
            if tok not in names:
                raise NameError(f"structured text: undeclared variable {tok}")
            out.append(f"V[{tok!r}]")
        else:
            out.append(tok)
    return " ".join(out)


class FunctionBlock:
    """One instance of the first FUNCTION_BLOCK in ``text``."""

    def __init__(self, text: str):
        text = _strip_comments(text)
        m = re.search(r"FUNCTION_BLOCK\s+(\w+)(.*?)END_FUNCTION_BLOCK", text, flags=re.S)
        if not m:
            raise SyntaxError("structured text: no FUNCTION_BLOCK ... END_FUNCTION_BLOCK")
        self.name, body = m.group(1), m.group(2)
        self.inputs, self.outputs, self.values, self.constants = [], [], {}, set()
        decl = re.compile(r"(VAR_INPUT|VAR_OUTPUT|VAR\s+CONSTANT|VAR)\b(.*?)END_VAR", flags=re.S)
        last = 0
        for sec in decl.finditer(body):
            kind = " ".join(sec.group(1).split())
            for line in sec.group(2).split(";"):
                if not line.strip():
                    continue
                dm = re.fullmatch(r"\s*(\w+)\s*:\s*(BOOL|LREAL|REAL)\s*(?::=\s*(.+?))?\s*", line)
                if not dm:
                    raise SyntaxError(f"structured text: cannot read the declaration {line.strip()!r}")
                name, typ, init = dm.groups()
                self.values[name] = (init.strip() == "TRUE") if typ == "BOOL" and init else (
                    False if typ == "BOOL" else float(init) if init else 0.0)
                {"VAR_INPUT": self.inputs, "VAR_OUTPUT": self.outputs}.get(kind, []).append(name)
                if kind == "VAR CONSTANT":
                    self.constants.add(name)
            last = sec.end()
        self._code = compile(self._python(body[last:]), f"<{self.name}>", "exec")

    def _python(self, statements: str) -> str:
        names = set(self.values)
        lines, depth = ["def cycle(V):"], 1
        for raw in re.split(r";|\b(THEN|ELSE)\b", statements):
            if raw is None:
                continue
            st = raw.strip()
            if not st:
                continue
            pad = "    " * depth
            if st == "THEN":
                continue
            if st.startswith("IF "):
                lines.append(f"{pad}if {_expression(st[3:], names)}:")
                depth += 1
            elif st.startswith("ELSIF "):
                lines.append(f"{'    ' * (depth - 1)}elif {_expression(st[6:], names)}:")
            elif st == "ELSE":
                lines.append(f"{'    ' * (depth - 1)}else:")
            elif st == "END_IF":
                lines.append(f"{pad}pass")
                depth -= 1
            elif st == "RETURN":
                lines.append(f"{pad}return")
            elif ":=" in st:
                target, expr = st.split(":=", 1)
                target = target.strip()
                if target not in names or target in self.constants or target in self.inputs:
                    raise NameError(f"structured text: cannot assign {target}")
                lines.append(f"{pad}V[{target!r}] = {_expression(expr, names)}")
            else:
                raise SyntaxError(f"structured text: cannot read the statement {st!r}")
        if depth != 1:
            raise SyntaxError("structured text: an IF without its END_IF")
        return "\n".join(lines) + "\n"

    def __call__(self, **inputs) -> dict:
        if set(inputs) != set(self.inputs):
            raise TypeError(f"{self.name} takes the inputs {self.inputs}, got {sorted(inputs)}")
        self.values.update({k: (bool(v) if isinstance(self.values[k], bool) else float(v)) for k, v in inputs.items()})
        ns: dict = {}
        exec(self._code, ns)
        ns["cycle"](self.values)
        return {k: self.values[k] for k in self.outputs}

"""The reproducibility contract: when two results folders say the same thing.

On one machine softstart writes the same bytes for the same input. Across machines the last digits move:
numpy picks its SIMD kernels by CPU (with AVX-512 its transcendental functions are other code than with
AVX2), so Ipopt starts from inputs that differ in the 16th digit and stops, within its tolerance, at a point
that differs in the 9th. This module states what any machine must reproduce and checks two files or two
folders against it. The tolerances, by the kind of number (told by its key or column name):

==================  ===========================================  ======================================
kind                which numbers                                 tolerance
==================  ===========================================  ======================================
overload            keys or columns naming ``overload`` or        relative 1e-6; 1e-4 in a map (the
                    ``lower_bound`` (factors over steady values)  robust profile, solved to Ipopt's tol
                                                                  1e-6, replayed on other logs); 5e-3
                                                                  on a Pareto front (its warm solves
                                                                  stop at tol 1e-6, and the torque it
                                                                  does not minimise is loosely fixed)
peak                under ``peak``, or ``min_``/``max_`` values   relative 1e-5, or 1e-5 of its scale
time of an event    ``peak_time_s``, ``settle_time_s``,           absolute 5 ms
                    ``*_time_to_*``, ``time_to_cap_s``,
                    ``first_taut_s``, ``breakaway_s``
percent             keys or columns naming ``percent``            absolute 1e-3 percentage points; 5e-2
                                                                  on a Pareto front
iterations          solver iteration counts                       not compared: Ipopt's path moves
any other number    columns of a table, entries of a record      1e-5 of its scale: a CSV column's
                                                                  largest magnitude, a JSON record's
                                                                  largest sibling (values near zero
                                                                  are held to that scale, not to
                                                                  their own)
printed number      numbers in Markdown, HTML, PLC and            the tolerance of its kind (by the
                    text files, and inside JSON strings           words before it) plus one unit of its
                                                                  last printed digit
figure (PNG)        the picture                                   same pixel size; its content is
                                                                  checked through the data it is
                                                                  drawn from (the CSV and JSON files)
report (HTML)       the page                                      by structure: the same text and tags
                                                                  with its numbers masked, the same
                                                                  number of figures; its numbers are
                                                                  summary.json's, compared there
==================  ===========================================  ======================================

Everything else (headers, words, keys, row counts, file names) must match exactly. ``compare_folders``
returns one ``Finding`` per file with the largest relative change and the worst ratio of a change to its
tolerance, so a real change is told from noise.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

import yaml

REL_OVERLOAD = 1e-6
#: overload tolerances of the studies whose figures are not one converged optimum each (file name patterns)
REL_OVERLOAD_OF = {"map": 1e-4, "pareto": 5e-3}
ABS_PERCENT_OF = {"pareto": 5e-2}
REL_PEAK = 1e-5
ABS_TIME_S = 5e-3
ABS_PERCENT = 1e-3
REL_SCALE = 1e-5

_NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?(?![\w])")
_DATA_URI = re.compile(r"data:image/png;base64,[A-Za-z0-9+/=\s]+")
_TIME_WORDS = ("peak_time", "settle_time", "time_to", "first_taut", "breakaway", "peak time", "settles")


def kind_of(name: str) -> str:
    """The kind of a number, from its key path or column name (see the module's table)."""
    n = name.lower()
    if "iterations" in n:
        return "iterations"
    if "percent" in n or ("gap" in n and "%" in n):
        return "percent"
    if any(w in n for w in _TIME_WORDS):
        return "time"
    if "overload" in n or "lower_bound" in n:
        return "overload"
    parts = re.split(r"[.\[\]]", n)
    if any(p == "peak" or p.startswith("min_") or p.startswith("max_") for p in parts):
        return "peak"
    return "other"


@dataclass
class Change:
    """One number that moved: where, its two values, the relative change and its ratio to the tolerance."""
    where: str
    old: float
    new: float
    kind: str
    tolerance: float

    @property
    def relative(self) -> float:
        d = abs(self.new - self.old)
        s = max(abs(self.old), abs(self.new))
        return d / s if s > 0 else 0.0

    @property
    def ratio(self) -> float:
        d = abs(self.new - self.old)
        return d / self.tolerance if self.tolerance > 0 else (math.inf if d > 0 else 0.0)


@dataclass
class Finding:
    """What one file's comparison found: the largest changes, and what breaks the contract."""
    name: str
    identical: bool = False
    largest_relative: Change | None = None
    worst: Change | None = None
    errors: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.errors

    def line(self) -> str:
        """One line for a person: the file, identical or its largest relative change, and any breach."""
        if self.identical:
            return f"{self.name}: identical"
        if self.errors:
            return f"{self.name}: OUTSIDE THE CONTRACT: {self.errors[0]}" + (
                f" (and {len(self.errors) - 1} more)" if len(self.errors) > 1 else "")
        if self.largest_relative is None:
            return f"{self.name}: differs only in its bytes (same numbers, same structure)"
        c = self.largest_relative
        w = self.worst
        return (f"{self.name}: within the contract; largest relative change {c.relative:.2e} at {c.where}; "
                f"worst {w.ratio:.2g} of its tolerance at {w.where} ({w.kind})")


class _Checker:
    def __init__(self, name: str):
        self.f = Finding(name)
        self.rel_overload = next((v for k, v in REL_OVERLOAD_OF.items() if k in name), REL_OVERLOAD)
        self.abs_percent = next((v for k, v in ABS_PERCENT_OF.items() if k in name), ABS_PERCENT)

    def error(self, msg: str) -> None:
        self.f.errors.append(msg)

    def number(self, where: str, old: float, new: float, kind: str, scale: float, printed_unit: float = 0.0):
        if old == new or (math.isnan(old) and math.isnan(new)):
            return
        if math.isnan(old) or math.isnan(new) or math.isinf(old) or math.isinf(new):
            self.error(f"{where}: {old!r} against {new!r}")
            return
        mag = max(abs(old), abs(new))
        if kind == "iterations":
            return
        if kind == "overload":
            tol = self.rel_overload * mag
        elif kind == "peak":
            tol = REL_PEAK * max(mag, scale)
        elif kind == "time":
            tol = ABS_TIME_S
        elif kind == "percent":
            tol = self.abs_percent
        else:
            tol = REL_SCALE * max(mag, scale)
        tol += printed_unit
        c = Change(where, old, new, kind, tol)
        if self.f.largest_relative is None or c.relative > self.f.largest_relative.relative:
            self.f.largest_relative = c
        if self.f.worst is None or c.ratio > self.f.worst.ratio:
            self.f.worst = c
        if abs(new - old) > tol:
            self.error(f"{where}: {old!r} became {new!r} (relative change {c.relative:.2e}; the contract "
                       f"allows {tol:.3g} for a number of kind '{kind}')")

    # --- structured data

    def tree(self, where: str, a, b) -> None:
        if isinstance(a, dict):
            if not isinstance(b, dict) or list(a) != list(b):
                self.error(f"{where or 'top level'}: keys {list(a)[:6]} against "
                           f"{list(b)[:6] if isinstance(b, dict) else type(b).__name__}")
                return
            scale = _scale(a.values())
            for k in a:
                self._item(f"{where}.{k}" if where else k, a[k], b[k], scale)
        elif isinstance(a, list):
            if not isinstance(b, list) or len(a) != len(b):
                self.error(f"{where}: a list of {len(a)} against "
                           f"{len(b) if isinstance(b, list) else type(b).__name__}")
                return
            scale = _scale(a)
            for i, (x, y) in enumerate(zip(a, b)):
                self._item(f"{where}[{i}]", x, y, scale)
        else:
            self._item(where, a, b, 0.0)

    def _item(self, where, a, b, scale):
        if isinstance(a, (dict, list)):
            self.tree(where, a, b)
        elif _is_number(a) and _is_number(b):
            self.number(where, float(a), float(b), kind_of(where), scale)
        elif isinstance(a, str) and isinstance(b, str):
            self.text(where, a, b)
        elif a != b:
            self.error(f"{where}: {a!r} against {b!r}")

    # --- tables and text

    def table(self, old: str, new: str) -> None:
        ra, rb = list(csv.reader(io.StringIO(old))), list(csv.reader(io.StringIO(new)))
        if not ra or not rb or ra[0] != rb[0]:
            self.error(f"header {ra[0] if ra else []} against {rb[0] if rb else []}")
            return
        if len(ra) != len(rb):
            self.error(f"{len(ra) - 1} rows against {len(rb) - 1}")
            return
        header = ra[0]
        scales: dict = {}  # a column's largest magnitude, computed when one of its cells differs
        for i, (x, y) in enumerate(zip(ra[1:], rb[1:]), start=2):
            if len(x) != len(y):
                self.error(f"row {i}: {len(x)} cells against {len(y)}")
                continue
            for j, (u, v) in enumerate(zip(x, y)):
                if u == v:
                    continue
                col = header[j] if j < len(header) else str(j)
                fu, fv = _float(u), _float(v)
                if fu is not None and fv is not None:
                    if j not in scales:
                        scales[j] = _scale(_float(r[j]) for r in ra[1:] if j < len(r))
                    self.number(f"row {i}, column {col}", fu, fv, kind_of(col), scales[j])
                else:
                    self.text(f"row {i}, column {col}", u, v)

    def text(self, where: str, old: str, new: str) -> None:
        """Words exactly; each printed number within its kind's tolerance plus one unit of its last digit."""
        ta, tb = _NUMBER.split(old), _NUMBER.split(new)
        na, nb = _NUMBER.findall(old), _NUMBER.findall(new)
        if ta != tb or len(na) != len(nb):
            self.error(f"{where}: the text differs near {_first_difference(old, new)!r}")
            return
        for k, (u, v) in enumerate(zip(na, nb)):
            context = (where + " " + ta[k][-40:]).strip()
            unit = max(_last_unit(u), _last_unit(v))
            self.number(f"{where} (printed number {k + 1}: {u})", float(u), float(v), kind_of(context), 0.0,
                        printed_unit=unit)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _float(s):
    try:
        v = float(s)
    except (TypeError, ValueError):
        return None
    return v


def _scale(values) -> float:
    m = 0.0
    for v in values:
        if _is_number(v) and math.isfinite(v):
            m = max(m, abs(float(v)))
    return m


def _last_unit(token: str) -> float:
    """One unit of a printed number's last digit: 1 for '1006', 1e-4 for '1.0989', 1e-8 for '1.5e-5'."""
    mant, _, exp = token.lower().partition("e")
    decimals = len(mant.split(".")[1]) if "." in mant else 0
    return 10.0 ** (-decimals + (int(exp) if exp else 0))


def _first_difference(a: str, b: str) -> str:
    i = next((k for k, (x, y) in enumerate(zip(a, b)) if x != y), min(len(a), len(b)))
    return a[max(0, i - 20):i + 20]


def _png_size(data: bytes):
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    return struct.unpack(">II", data[16:24])


def compare_bytes(name: str, old: bytes, new: bytes) -> Finding:
    """Compare two versions of one results file under the contract; ``name`` tells the file's kind."""
    c = _Checker(name)
    if old == new:
        c.f.identical = True
        return c.f
    suffix = Path(name).suffix.lower()
    try:
        if suffix == ".png":
            sa, sb = _png_size(old), _png_size(new)
            if sa is None or sa != sb:
                c.error(f"a figure of {sa} pixels became {sb}")
        elif suffix == ".json":
            c.tree("", json.loads(old), json.loads(new))
        elif suffix in (".yaml", ".yml"):
            c.tree("", yaml.safe_load(old), yaml.safe_load(new))
        elif suffix == ".csv":
            c.table(old.decode("utf-8"), new.decode("utf-8"))
        elif suffix in (".html", ".htm"):
            a, b = old.decode("utf-8"), new.decode("utf-8")
            ia, ib = _DATA_URI.findall(a), _DATA_URI.findall(b)
            if len(ia) != len(ib):
                c.error(f"{len(ia)} embedded figures against {len(ib)}")
            ma, mb = (_NUMBER.sub("#", _DATA_URI.sub("data:image/png;base64,...", t)) for t in (a, b))
            if ma != mb:
                c.error(f"the page's structure differs near {_first_difference(ma, mb)!r}")
        else:  # Markdown, IEC 61131-3 structured text, any other text
            c.text("text", old.decode("utf-8"), new.decode("utf-8"))
    except (ValueError, UnicodeDecodeError) as e:
        c.error(f"cannot be read as {suffix or 'text'}: {e}")
    return c.f


def compare_folders(old: Path, new: Path) -> list[Finding]:
    """Every file of two results folders, compared under the contract (subfolders included); a file that
    only one folder has is a finding with an error."""
    old, new = Path(old), Path(new)
    names = sorted({p.relative_to(old).as_posix() for p in old.rglob("*") if p.is_file()
                    and not p.name.startswith(".")}
                   | {p.relative_to(new).as_posix() for p in new.rglob("*") if p.is_file()
                      and not p.name.startswith(".")})
    out = []
    for n in names:
        a, b = old / n, new / n
        if not a.exists() or not b.exists():
            f = Finding(n)
            f.errors.append("only in " + (str(new) if b.exists() else str(old)))
            out.append(f)
        else:
            out.append(compare_bytes(n, a.read_bytes(), b.read_bytes()))
    return out


def main(argv=None) -> int:
    """``python -m softstart.reproducibility OLD NEW``: a line per file that changed, with its largest
    relative change and the worst ratio to its tolerance; exit 1 if a file breaks the contract."""
    import sys
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m softstart.reproducibility OLD_FOLDER NEW_FOLDER", file=sys.stderr)
        return 2
    for arg in args:
        if not Path(arg).is_dir():
            print(f"softstart.reproducibility: error: {arg}: expected a results folder", file=sys.stderr)
            return 2
    findings = compare_folders(Path(args[0]), Path(args[1]))
    for f in findings:
        if not f.identical:
            print(f.line())
    same = sum(f.identical for f in findings)
    bad = [f for f in findings if not f.ok]
    print(f"{len(findings)} files: {same} identical, {len(findings) - same - len(bad)} within the contract, "
          f"{len(bad)} outside it")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Mutation testing of the safety code with a small AST mutator; prints the mutation score.

Why our own: a few hundred mutants of nine small modules, each judged by the tests that are
meant to protect it, in a scratch copy of the repository (the shared working tree is never
touched). Mutation operators: arithmetic operator swaps, comparison flips (< <=, > >=,
== !=), boolean operator swap (and/or), ``not`` removal, integer/float constants +-1,
True/False flips, and statement deletion (an expression statement, assignment or return
replaced by ``pass``).

Usage (from the repository root; slow, about 30 min for every mutant of every target
on the 2-core machine, so it is not part of the test suite: pytest collects only
``tests/``, and CI runs ``scripts/test.sh``, which does not call this script)::

    .venv/bin/python scripts/mutation.py                      # all targets, every mutant
    .venv/bin/python scripts/mutation.py --target dbc/e2e.py  # one target
    .venv/bin/python scripts/mutation.py --max 25             # an even sample per target
    .venv/bin/python scripts/mutation.py --report /tmp/mut.txt

A mutant is *killed* when its tests fail (or time out). Goal: >= 90 % killed; survivors are
listed with their line and operator so each gets a test or an explanation (docs/safety.md).
Exit status 0 when the score reaches the goal. Not generated, as equivalent by
construction: duplicates, mutants of annotations under ``from __future__ import
annotations`` and deletion of a function's final ``return None`` (see ``_not_code``).
"""

from __future__ import annotations

import argparse
import ast
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# target -> (tests that protect it, fastest first since a mutant stops at the first
# failure; functions to mutate or None for the whole module)
TARGETS: dict[str, tuple[list[str], set[str] | None]] = {
    "dbc/limits.py": (["tests/dbc/test_dbc_limits.py", "tests/dbc/test_dbc_periods.py",
                       "tests/robustness/test_safety_boundaries.py",
                       "tests/robustness/test_limit_constants.py", "tests/plant_intake",
                       "tests/ecu_safety",
                       "tests/robustness/test_stateful_limiter_monitor.py"], None),
    "dbc/e2e.py": (["tests/robustness/test_e2e_boundaries.py", "tests/dbc",
                    "tests/robustness/test_fault_wrapper.py"], None),
    "dbc/codec.py": (["tests/dbc/test_dbc_receiver.py", "tests/robustness/test_fault_wrapper.py",
                      "tests/dbc", "tests/robustness/test_stateful_receivers.py",
                      "tests/robustness/test_fuzz.py"], {"_feed", "stale", "feed"}),
    "ecu/modes.py": (["tests/robustness/test_safety_boundaries.py", "tests/ecu_runtime",
                      "tests/robustness/test_stateful_modes.py"], None),
    "ecu/safety/limiter.py": (["tests/robustness/test_safety_boundaries.py", "tests/ecu_safety",
                               "tests/robustness/test_stateful_limiter_monitor.py"], None),
    "ecu/safety/monitor.py": (["tests/robustness/test_safety_boundaries.py", "tests/ecu_safety",
                               "tests/robustness/test_stateful_limiter_monitor.py"], None),
    "plant/intake.py": (["tests/plant_intake", "tests/dbc/test_dbc_periods.py"], None),
    # the sensor sanitiser: its readable form, the compiled stage and the stage's wrapper
    "ecu/inputs.py": (["tests/ecu_control/test_control_input_stage.py",
                       "tests/ecu_control/test_control_controller.py"],
                      {"apply", "_general", "_as_float", "_store_scalars"}),
    "ecu/_step_kernel.py": (["tests/ecu_control/test_control_input_stage.py"],
                            {"input_stage", "_complementary", "_lowpass", "_wrap",
                             "moving_mean", "load_stage", "_clip", "wheel_speed_observer"}),
}

_ARITH = {ast.Add: ast.Sub, ast.Sub: ast.Add, ast.Mult: ast.Div, ast.Div: ast.Mult,
          ast.FloorDiv: ast.Mult, ast.Mod: ast.FloorDiv, ast.BitAnd: ast.BitOr,
          ast.BitOr: ast.BitAnd, ast.BitXor: ast.BitOr, ast.LShift: ast.RShift,
          ast.RShift: ast.LShift}
_CMP = {ast.Lt: ast.LtE, ast.LtE: ast.Lt, ast.Gt: ast.GtE, ast.GtE: ast.Gt, ast.Eq: ast.NotEq,
        ast.NotEq: ast.Eq, ast.Is: ast.IsNot, ast.IsNot: ast.Is, ast.In: ast.NotIn,
        ast.NotIn: ast.In}


@dataclass(frozen=True)
class Mutant:
    target: str
    index: int
    line: int
    op: str
    text: str = ""  # the original source line, for the report


def _in_scope(tree: ast.AST, funcs: set[str] | None) -> list[ast.AST]:
    """Nodes eligible for mutation: inside the named functions (or all, minus docstrings)."""
    roots: list[ast.AST] = []
    if funcs is None:
        roots = [tree]
    else:
        roots = [n for n in ast.walk(tree)
                 if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef) and n.name in funcs]
    out: list[ast.AST] = []
    for r in roots:
        for n in ast.walk(r):
            out.append(n)
    return out


def _not_code(tree: ast.Module) -> set[int]:
    """Nodes whose mutants are equivalent by construction, never generated.

    - annotations, when the module has ``from __future__ import annotations`` (they are
      strings, never evaluated: ``int | None`` -> ``int & None`` changes nothing);
    - a function's final ``return`` / ``return None`` (deleting it returns None anyway).
    """
    skip: set[int] = set()
    lazy = any(isinstance(n, ast.ImportFrom) and n.module == "__future__"
               and any(a.name == "annotations" for a in n.names) for n in tree.body)
    for n in ast.walk(tree):
        if lazy:
            anns: list[ast.AST | None] = []
            if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef):
                anns.append(n.returns)
                a = n.args
                anns.extend(x.annotation for x in [*a.posonlyargs, *a.args, *a.kwonlyargs,
                                                   *filter(None, (a.vararg, a.kwarg))])
            elif isinstance(n, ast.AnnAssign):
                anns.append(n.annotation)
            for ann in anns:
                if ann is not None:
                    skip.update(id(x) for x in ast.walk(ann))
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef):
            last = n.body[-1]
            if isinstance(last, ast.Return) and (
                    last.value is None or (isinstance(last.value, ast.Constant)
                                           and last.value.value is None)):
                skip.update(id(x) for x in ast.walk(last))
    return skip


def _sites(tree: ast.AST, funcs: set[str] | None) -> list[tuple[ast.AST, str]]:
    sites: list[tuple[ast.AST, str]] = []
    skip = _not_code(tree) if isinstance(tree, ast.Module) else set()
    docstrings = {id(n.body[0].value) for n in ast.walk(tree)
                  if isinstance(n, ast.Module | ast.FunctionDef | ast.ClassDef) and n.body
                  and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value,
                                                                    ast.Constant)}
    for n in _in_scope(tree, funcs):
        if id(n) in skip:
            continue
        if isinstance(n, ast.BinOp) and type(n.op) in _ARITH:
            sites.append((n, f"binop {type(n.op).__name__}"))
        elif isinstance(n, ast.Compare):
            for i, op in enumerate(n.ops):
                if type(op) in _CMP:
                    sites.append((n, f"cmp{i} {type(op).__name__}"))
        elif isinstance(n, ast.BoolOp):
            sites.append((n, f"boolop {type(n.op).__name__}"))
        elif isinstance(n, ast.UnaryOp) and isinstance(n.op, ast.Not):
            sites.append((n, "not-removal"))
        elif isinstance(n, ast.Constant) and id(n) not in docstrings:
            if isinstance(n.value, bool):
                sites.append((n, "bool-flip"))
            elif isinstance(n.value, int | float) and not isinstance(n.value, bool):
                sites.append((n, "const+1"))
                sites.append((n, "const-1"))
        elif isinstance(n, ast.Expr | ast.Assign | ast.AugAssign | ast.Return) and not (
                isinstance(n, ast.Expr) and id(n.value) in docstrings):
            sites.append((n, "delete"))
    return sites


class _Apply(ast.NodeTransformer):
    def __init__(self, node: ast.AST, op: str) -> None:
        self.node, self.op = node, op

    def generic_visit(self, n: ast.AST) -> ast.AST:
        n = super().generic_visit(n)
        if n is not self.node:
            return n
        op = self.op
        if op.startswith("binop"):
            n.op = _ARITH[type(n.op)]()
        elif op.startswith("cmp"):
            i = int(op[3:].split()[0])
            n.ops[i] = _CMP[type(n.ops[i])]()
        elif op.startswith("boolop"):
            n.op = ast.Or() if isinstance(n.op, ast.And) else ast.And()
        elif op == "not-removal":
            return n.operand
        elif op == "bool-flip":
            n.value = not n.value
        elif op in ("const+1", "const-1"):
            n.value = n.value + (1 if op == "const+1" else -1)
        elif op == "delete":
            return ast.copy_location(ast.Pass(), n)
        return n


def mutants_of(target: str) -> list[tuple[Mutant, str]]:
    """Every mutant of one target file as (descriptor, mutated source)."""
    src = (ROOT / target).read_text()
    funcs = TARGETS[target][1]
    out = []
    seen = {ast.unparse(ast.parse(src))}  # the original and duplicates are not mutants
    n_sites = len(_sites(ast.parse(src), funcs))
    for i in range(n_sites):
        tree = ast.parse(src)
        node, op = _sites(tree, funcs)[i]
        line = getattr(node, "lineno", 0)
        new = ast.fix_missing_locations(_Apply(node, op).visit(tree))
        try:
            code = ast.unparse(new)
            compile(code, target, "exec")
        except (SyntaxError, ValueError):
            continue
        if code in seen:
            continue
        seen.add(code)
        text = src.splitlines()[line - 1].strip() if line else ""
        out.append((Mutant(target, i, line, op, text), code))
    return out


def _run_tests(work: Path, tests: list[str], timeout_s: float) -> bool:
    """True when the tests pass (the mutant survived)."""
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
           "-p", "no:randomly", *[t for t in tests if (work / t).exists()]]
    try:
        proc = subprocess.run(cmd, cwd=work, capture_output=True, timeout=timeout_s,
                              env={"PYTHONPATH": str(work), "PATH": "/usr/bin:/bin",
                                   # never a stale .pyc: a same-size mutant written within
                                   # the same second would otherwise reuse the last one
                                   "PYTHONDONTWRITEBYTECODE": "1",
                                   "HOME": "/tmp", "NUMBA_CACHE_DIR": "/tmp/numba-mut"})
    except subprocess.TimeoutExpired:
        return False
    return proc.returncode == 0


def _scratch() -> Path:
    work = Path(tempfile.mkdtemp(prefix="mutation-"))
    for name in ("dbc", "ecu", "plant", "sil", "tests", "pyproject.toml"):
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, work / name, ignore=shutil.ignore_patterns("__pycache__"))
        elif src.exists():
            shutil.copy2(src, work / name)
    return work


def run_target(target: str, max_mutants: int | None, jobs: int, timeout_s: float
               ) -> tuple[int, list[Mutant]]:
    """(mutants tried, survivors) for one target."""
    muts = mutants_of(target)
    if max_mutants is not None and len(muts) > max_mutants:
        step = len(muts) / max_mutants  # an even sample over the file
        muts = [muts[int(k * step)] for k in range(max_mutants)]
    tests = TARGETS[target][0]
    works = [_scratch() for _ in range(jobs)]

    def one(args: tuple[int, tuple[Mutant, str]]) -> Mutant | None:
        k, (mut, code) = args
        work = works[k % jobs]
        path = work / target
        original = (ROOT / target).read_text()
        path.write_text(code)
        try:
            survived = _run_tests(work, tests, timeout_s)
        finally:
            path.write_text(original)
        return mut if survived else None

    survivors: list[Mutant] = []
    # each worker owns one scratch copy; mutants are dealt round-robin per worker
    with ThreadPoolExecutor(jobs) as pool:
        chunks = [[(k, m) for k, m in enumerate(muts) if k % jobs == w] for w in range(jobs)]
        for res in pool.map(lambda ch: [one(a) for a in ch], chunks):
            survivors.extend(m for m in res if m is not None)
    for w in works:
        shutil.rmtree(w, ignore_errors=True)
    return len(muts), sorted(survivors, key=lambda m: m.line)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", action="append", choices=sorted(TARGETS))
    ap.add_argument("--max", type=int, default=None, help="max mutants per target (sampled)")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per mutant")
    ap.add_argument("--report", type=Path, default=None, help="also write the report here")
    args = ap.parse_args(argv)
    lines: list[str] = []

    def say(text: str) -> None:
        print(text, flush=True)
        lines.append(text)
        if args.report is not None:
            args.report.write_text("\n".join(lines) + "\n")

    total = killed = 0
    for target in args.target or list(TARGETS):
        n, surv = run_target(target, args.max, args.jobs, args.timeout)
        total += n
        killed += n - len(surv)
        score = 100.0 * (n - len(surv)) / n if n else float("nan")
        say(f"{target}: {n - len(surv)}/{n} killed ({score:.1f} %)")
        for m in surv:
            say(f"  survived: line {m.line}: {m.op}: {m.text}")
    score = 100.0 * killed / total if total else float("nan")
    say(f"mutation score: {killed}/{total} killed = {score:.1f} % (goal >= 90 %)")
    return 0 if score >= 90.0 else 1


if __name__ == "__main__":
    sys.exit(main())

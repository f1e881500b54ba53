"""Sandboxed execution of LLM-written policy code.

This is the only place policy code is ever executed.  Safety rests on an AST
allow-list (:func:`check_ast`) rather than on restricting ``exec``'s namespace:
with attribute access, subscripts, underscore names and dangerous builtins all
refused, there is no route from a policy to Python internals.  The namespace is
nevertheless minimal as a second layer, and a tracer bounds executed lines and
wall-clock time so loops cannot run away.
"""

from __future__ import annotations

import ast
import keyword
import sys
import time
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass
from types import CodeType, FrameType, TracebackType
from typing import Any, Literal

from nesyro.policy.parse import (
    MAX_RANGE,
    SKILL_MODULES,
    PolicyError,
    SkillCall,
    _int_literal,
    _is_main_guard,
    _parse_source,
    extract_code,
    range_size,
)

__all__ = [
    "LINES_PER_STEP",
    "MAX_RANGE",
    "SandboxResult",
    "SandboxViolation",
    "Status",
    "check_ast",
    "run_policy",
]

#: ``unvalidated_call``: the code was about to make a call other than the next validated one
#: (stopped before it reached the world); ``incomplete``: it ended before making them all.
Status = Literal[
    "ok", "refused", "step_budget", "timeout", "error", "unvalidated_call", "incomplete"
]

#: Default line budget per allowed skill call (loops and prints cost lines too).
LINES_PER_STEP = 50
#: Cap on captured ``print`` lines so output cannot grow without bound.
MAX_OUTPUT_LINES = 1_000

_FILENAME = "<policy>"
_SAFE_BUILTINS = ("range", "print", "len")
_MSG_LIMIT = 300

# Refused even if the namespace would not provide them: defence in depth.
_DENIED_NAMES = frozenset(
    {
        "exec", "eval", "open", "compile", "globals", "locals", "vars", "getattr",
        "setattr", "delattr", "hasattr", "breakpoint", "input", "type", "object", "dir",
        "help", "memoryview", "super", "classmethod", "staticmethod", "property", "id",
        "exit", "quit", "copyright", "credits", "license", "sys", "os", "builtins",
    }
)  # fmt: skip

_ALLOWED_NODES: frozenset[type[ast.AST]] = frozenset(
    {
        ast.Module, ast.Expr, ast.Call, ast.Name, ast.Load, ast.Store, ast.Constant,
        ast.List, ast.Tuple, ast.For, ast.If, ast.Compare, ast.BoolOp, ast.UnaryOp,
        ast.FunctionDef, ast.arguments, ast.Return, ast.Pass, ast.Assign, ast.ImportFrom,
        ast.alias, ast.Eq, ast.NotEq, ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.Is, ast.IsNot,
        ast.In, ast.NotIn, ast.And, ast.Or, ast.Not, ast.USub, ast.UAdd,
    }
)  # fmt: skip
_CONSTANT_TYPES = (str, int, float, bool, type(None))

_DESCRIBE: dict[type[ast.AST], str] = {
    ast.Import: "`import`",
    ast.Attribute: "attribute access",
    ast.Subscript: "subscripting",
    ast.Lambda: "lambda",
    ast.ListComp: "a comprehension",
    ast.SetComp: "a comprehension",
    ast.DictComp: "a comprehension",
    ast.GeneratorExp: "a generator expression",
    ast.While: "a while-loop",
    ast.With: "`with`",
    ast.AsyncWith: "`async with`",
    ast.Try: "try/except",
    ast.Raise: "`raise`",
    ast.Global: "`global`",
    ast.Nonlocal: "`nonlocal`",
    ast.ClassDef: "a class definition",
    ast.AsyncFunctionDef: "`async def`",
    ast.AsyncFor: "`async for`",
    ast.Yield: "`yield`",
    ast.YieldFrom: "`yield from`",
    ast.Await: "`await`",
    ast.Starred: "starred unpacking",
    ast.JoinedStr: "an f-string",
    ast.FormattedValue: "an f-string",
    ast.NamedExpr: "`:=`",
    ast.Delete: "`del`",
    ast.BinOp: "arithmetic",
    ast.AugAssign: "augmented assignment",
    ast.AnnAssign: "annotated assignment",
    ast.Dict: "a dict literal",
    ast.Set: "a set literal",
    ast.IfExp: "a conditional expression",
    ast.Assert: "`assert`",
    ast.Match: "`match`",
    ast.Slice: "slicing",
    ast.Break: "`break`",
    ast.Continue: "`continue`",
}

_ADVICE = "write skill calls, literal for-loops, if-statements and assignments to plain names"


class SandboxViolation(PolicyError):
    """Policy code uses a construct outside the sandbox's allow-list."""


@dataclass(frozen=True)
class SandboxResult:
    """Outcome of :func:`run_policy`.

    ``calls`` are the skill calls actually made, in order; ``error`` is a
    one-line reason whenever ``status`` is not ``"ok"``; ``output`` holds what
    the policy printed.
    """

    calls: tuple[SkillCall, ...]
    error: str | None
    status: Status
    output: tuple[str, ...] = ()


def _violation(node: ast.AST, what: str, advice: str = _ADVICE) -> SandboxViolation:
    line = getattr(node, "lineno", None)
    prefix = f"line {line}: " if line else ""
    return SandboxViolation(f"{prefix}{what} is not allowed; {advice}", line)


class _Checker:
    """Structured allow-list walk; context (loop iterable, inside main) matters here."""

    def __init__(self, skills: frozenset[str] | None) -> None:
        self.skills = skills
        self.main_defined = False
        self.guard_names: set[int] = set()  # ids of the `__name__` nodes in the idiom

    def module(self, tree: ast.Module) -> None:
        for node in tree.body:
            self.stmt(node, top=True, in_main=False)
        self.walk(tree)

    def body(self, stmts: list[ast.stmt], in_main: bool) -> None:
        for node in stmts:
            self.stmt(node, top=False, in_main=in_main)

    def stmt(self, node: ast.stmt, *, top: bool, in_main: bool) -> None:
        if isinstance(node, ast.Pass):
            return
        if isinstance(node, ast.Expr):
            self.expr(node.value, in_main)
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                self.store(target, allow_tuple=False)
            self.expr(node.value, in_main)
        elif isinstance(node, ast.For):
            if node.orelse:
                raise _violation(node.orelse[0], "for-else")
            self.store(node.target, allow_tuple=True)
            self.loop_iter(node.iter, in_main)
            self.body(node.body, in_main)
        elif isinstance(node, ast.If):
            if _is_main_guard(node) and isinstance(node.test, ast.Compare):
                self.guard_names.add(id(node.test.left))
            else:
                self.expr(node.test, in_main)
            self.body(node.body, in_main)
            self.body(node.orelse, in_main)
        elif isinstance(node, ast.FunctionDef):
            self.function_def(node, top)
        elif isinstance(node, ast.Return):
            if not in_main:
                raise _violation(node, "`return` outside main()")
            if node.value is not None:
                self.expr(node.value, in_main)
        elif isinstance(node, ast.ImportFrom):
            self.import_from(node)
        else:
            raise _violation(node, _describe(node))

    def function_def(self, node: ast.FunctionDef, top: bool) -> None:
        if node.decorator_list:
            raise _violation(node.decorator_list[0], "a decorator", "write `def main():`")
        if node.name != "main":
            raise _violation(node, f"defining `{node.name}`", "only `def main():` may be defined")
        if not top:
            raise _violation(node, "a nested `def main():`", "define main() at the top level")
        if self.main_defined:
            raise _violation(node, "redefining main()", "define main() once")
        a = node.args
        if a.posonlyargs or a.args or a.vararg or a.kwonlyargs or a.kwarg or a.defaults:
            raise _violation(node, "a main() with parameters", "write `def main():`")
        if a.kw_defaults or node.returns is not None or getattr(node, "type_params", None):
            raise _violation(node, "an annotated main()", "write `def main():`")
        self.main_defined = True
        self.body(node.body, in_main=True)

    def import_from(self, node: ast.ImportFrom) -> None:
        hint = "only `from skill_code import ...` of skill names is allowed"
        if node.level or node.module not in SKILL_MODULES:
            source = "." * node.level + (node.module or "")
            raise _violation(node, f"importing from `{source}`", hint)
        for alias in node.names:
            if alias.asname is not None:
                raise _violation(node, "an import alias", "use skill names as they are")
            if alias.name == "*":
                continue
            if self.skills is not None and alias.name not in self.skills:
                raise _violation(node, f"importing `{alias.name}` (not a skill)", hint)
            self.check_name(node, alias.name)

    def loop_iter(self, it: ast.expr, in_main: bool) -> None:
        if isinstance(it, ast.List | ast.Tuple):
            self.expr(it, in_main)
            return
        if isinstance(it, ast.Call) and isinstance(it.func, ast.Name) and it.func.id == "range":
            bounds = [_int_literal(a) for a in it.args]
            if it.keywords or not 1 <= len(bounds) <= 3 or None in bounds:
                raise _violation(it, "this range()", "use 1-3 integer literals, e.g. `range(3)`")
            try:
                size = range_size(range(*(b for b in bounds if b is not None)))
            except ValueError:
                raise _violation(it, "a zero range() step", "use e.g. `range(3)`") from None
            if size > MAX_RANGE:
                raise _violation(it, f"a range() over {size} items", f"use at most {MAX_RANGE}")
            return
        raise _violation(
            it, "iterating over a computed value", "loop over a literal list or range(<int>)"
        )

    def store(self, target: ast.expr, *, allow_tuple: bool) -> None:
        if isinstance(target, ast.Name):
            name = target.id
            self.check_name(target, name)
            reserved = name in _SAFE_BUILTINS or name == "main"
            if reserved or (self.skills is not None and name in self.skills):
                raise _violation(target, f"rebinding `{name}`", "choose another variable name")
            return
        if allow_tuple and isinstance(target, ast.Tuple | ast.List):
            for elt in target.elts:
                self.store(elt, allow_tuple=True)
            return
        raise _violation(target, f"assigning to `{_unparse(target)}`", "assign to a plain name")

    def expr(self, node: ast.expr, in_main: bool) -> None:
        if isinstance(node, ast.Constant):
            if type(node.value) not in _CONSTANT_TYPES:
                raise _violation(node, f"a {type(node.value).__name__} constant")
        elif isinstance(node, ast.Name):
            self.check_name(node, node.id)
        elif isinstance(node, ast.List | ast.Tuple):
            for elt in node.elts:
                self.expr(elt, in_main)
        elif isinstance(node, ast.Call):
            self.call(node, in_main)
        elif isinstance(node, ast.Compare):
            self.expr(node.left, in_main)
            for c in node.comparators:
                self.expr(c, in_main)
        elif isinstance(node, ast.BoolOp):
            for v in node.values:
                self.expr(v, in_main)
        elif isinstance(node, ast.UnaryOp):
            self.expr(node.operand, in_main)
        else:
            raise _violation(node, _describe(node))

    def call(self, node: ast.Call, in_main: bool) -> None:
        func = node.func
        if not isinstance(func, ast.Name):
            raise _violation(node, f"calling `{_unparse(func)}`", "call skills by name")
        name = func.id
        self.check_name(func, name)
        if name == "range":
            raise _violation(node, "range() outside a for-loop header", "use `for i in range(3):`")
        if name == "main":
            if in_main:
                raise _violation(node, "main() calling itself", "write the calls out")
        elif name not in _SAFE_BUILTINS and self.skills is not None and name not in self.skills:
            raise _violation(
                node,
                f"calling `{name}` (not a skill)",
                f"skills are: {', '.join(sorted(self.skills))}",
            )
        if node.keywords:
            raise _violation(node, "a keyword argument", "pass arguments positionally")
        for arg in node.args:
            self.expr(arg, in_main)

    def check_name(self, node: ast.AST, name: str) -> None:
        if name.startswith("_") and name != "_":
            raise _violation(node, f"the name `{name}`", "don't use names starting with `_`")
        if name in _DENIED_NAMES:
            raise _violation(node, f"using `{name}`", "only skills, range, print and len exist")

    def walk(self, tree: ast.Module) -> None:
        """Second, context-free pass: every node, name and constant is re-checked."""
        for node in ast.walk(tree):
            if type(node) not in _ALLOWED_NODES:
                raise _violation(node, _describe(node))
            if isinstance(node, ast.Name) and id(node) not in self.guard_names:
                self.check_name(node, node.id)
            if isinstance(node, ast.Constant) and type(node.value) not in _CONSTANT_TYPES:
                raise _violation(node, f"a {type(node.value).__name__} constant")


def _describe(node: ast.AST) -> str:
    return _DESCRIBE.get(type(node), f"`{type(node).__name__}`")


def _unparse(node: ast.AST) -> str:
    text = " ".join(ast.unparse(node).split())
    return text if len(text) <= 60 else text[:57] + "..."


def _checked_tree(source: str, skills: frozenset[str] | None) -> ast.Module:
    tree = _parse_source(source, SandboxViolation)
    try:
        _Checker(skills).module(tree)
    except RecursionError:
        raise SandboxViolation("policy code is nested too deeply") from None
    return tree


def check_ast(code: str, skills: Collection[str] | None = None) -> None:
    """Raise :class:`SandboxViolation` unless ``code`` is inside the allow-list.

    Markdown fences are stripped first, as in :func:`run_policy`.  With
    ``skills`` given, calls and ``from skill_code import`` must name one of them
    (or range/print/len/main); without, any non-denied plain name is accepted.
    """
    _checked_tree(extract_code(code), None if skills is None else frozenset(skills))


class _StepBudget(BaseException):
    """Raised inside the policy to stop it; BaseException so skills' handlers miss it."""


class _Timeout(BaseException):
    """Raised inside the policy when the wall-clock deadline passes."""


class _BadArgument(Exception):
    """A skill was called with something other than an object name."""


class _Unvalidated(BaseException):
    """The policy is about to make a call that is not the next validated one; BaseException
    so that nothing between the call and the sandbox can swallow it."""


def _one_line(text: str) -> str:
    text = " ".join(text.split())
    return text if len(text) <= _MSG_LIMIT else text[: _MSG_LIMIT - 3] + "..."


def _policy_line(frame: FrameType | None) -> int:
    while frame is not None and frame.f_code.co_filename != _FILENAME:
        frame = frame.f_back
    return frame.f_lineno if frame is not None else 0


def _traceback_line(tb: TracebackType | None) -> int | None:
    line = None
    while tb is not None:
        if tb.tb_frame.f_code.co_filename == _FILENAME:
            line = tb.tb_lineno
        tb = tb.tb_next
    return line


class _StripImports(ast.NodeTransformer):
    """``from skill_code import ...`` is a no-op: skills are already bound."""

    def visit_ImportFrom(self, node: ast.ImportFrom) -> ast.Pass:
        return ast.copy_location(ast.Pass(), node)


class _Run:
    """State of one execution: recorded calls, budgets, deadline, printed output."""

    def __init__(
        self,
        skills: Mapping[str, Callable[..., object]],
        objects: Collection[str],
        max_steps: int,
        max_lines: int,
        time_limit_s: float,
        expected: tuple[SkillCall, ...] | None = None,
    ) -> None:
        self.skills = skills
        self.expected = expected
        self.objects = frozenset(objects)
        self.max_steps = max_steps
        self.max_lines = max_lines
        self.time_limit_s = time_limit_s
        self.deadline = 0.0
        self.lines = 0
        self.main_called = False
        self.calls: list[SkillCall] = []
        self.output: list[str] = []

    def namespace(self) -> dict[str, Any]:
        env: dict[str, Any] = {
            "__builtins__": {"range": range, "print": self.print, "len": len},
            "__name__": "__main__",
        }
        reserved = {*_SAFE_BUILTINS, "main", *self.skills}
        for obj in self.objects:
            bindable = obj.isidentifier() and not keyword.iskeyword(obj)
            if bindable and not obj.startswith("_") and obj not in reserved:
                env[obj] = obj
        for name, fn in self.skills.items():
            env[name] = self.wrap(name, fn)
        return env

    def print(self, *args: object) -> None:
        if len(self.output) < MAX_OUTPUT_LINES:
            self.output.append(_one_line(" ".join(str(a) for a in args)))

    def wrap(self, name: str, fn: Callable[..., object]) -> Callable[..., object]:
        def skill(*args: object) -> object:
            return self.call(name, fn, args)

        skill.__name__ = skill.__qualname__ = name
        return skill

    def call(self, name: str, fn: Callable[..., object], args: tuple[object, ...]) -> object:
        line = _policy_line(sys._getframe(1))
        self.check_deadline(line)
        if len(self.calls) >= self.max_steps:
            raise _StepBudget(f"line {line}: step budget of {self.max_steps} skill calls exceeded")
        for i, arg in enumerate(args, start=1):
            if not isinstance(arg, str) or arg not in self.objects:
                raise _BadArgument(
                    f"line {line}: argument {i} of `{name}` must be an object name, got {arg!r}"
                )
        made = SkillCall(name, tuple(str(a) for a in args), line)
        if self.expected is not None:
            self.check_validated(made)
        self.calls.append(made)
        result = fn(*args)
        self.check_deadline(line)
        return result

    def check_validated(self, made: SkillCall) -> None:
        """The run-time half of "what runs is what was validated": the k-th call the code makes
        must be the k-th validated call, or nothing more reaches the world."""
        assert self.expected is not None
        k = len(self.calls)
        where = f"line {made.line}: " if made.line else ""
        if k >= len(self.expected):
            raise _Unvalidated(
                f"{where}`{made}` would be call {k + 1}, but only {len(self.expected)} calls "
                "were validated; stopped before it ran"
            )
        want = self.expected[k]
        if (made.skill, made.args) != (want.skill, want.args):
            raise _Unvalidated(
                f"{where}`{made}` is not the validated call {k + 1} (`{want}`); stopped "
                "before it ran"
            )

    def check_deadline(self, line: int) -> None:
        if time.monotonic() > self.deadline:
            raise _Timeout(f"line {line}: time limit of {self.time_limit_s:g}s exceeded")

    def global_trace(self, frame: FrameType, event: str, arg: object) -> Any:
        if frame.f_code.co_filename != _FILENAME:
            return None  # skills and the sandbox itself run untraced
        if frame.f_code.co_name == "main":
            self.main_called = True
        return self.local_trace

    def local_trace(self, frame: FrameType, event: str, arg: object) -> Any:
        if event == "line":
            self.lines += 1
            if self.lines > self.max_lines:
                raise _StepBudget(
                    f"line {frame.f_lineno}: step budget exceeded ({self.max_lines} executed lines)"
                )
            self.check_deadline(frame.f_lineno)
        return self.local_trace

    def execute(self, compiled: CodeType) -> SandboxResult:
        env = self.namespace()
        previous = sys.gettrace()
        status: Status = "ok"
        error: str | None = None
        self.deadline = time.monotonic() + self.time_limit_s
        sys.settrace(self.global_trace)
        try:
            exec(compiled, env)  # the one sanctioned exec: AST already allow-listed
            main = env.get("main")
            if not self.main_called and callable(main):
                main()  # a defined-but-uncalled main() is still the plan
        except _StepBudget as e:
            status, error = "step_budget", str(e)
        except _Timeout as e:
            status, error = "timeout", str(e)
        except _BadArgument as e:
            status, error = "error", str(e)
        except _Unvalidated as e:
            status, error = "unvalidated_call", str(e)
        except Exception as e:
            line = _traceback_line(e.__traceback__)
            where = f"line {line}: " if line else ""
            status, error = "error", f"{where}{type(e).__name__}: {e}"
        finally:
            sys.settrace(previous)
        expected = self.expected
        if status == "ok" and expected is not None and len(self.calls) < len(expected):
            status = "incomplete"
            error = (
                f"the code ended after {len(self.calls)} of the {len(expected)} validated "
                f"calls; `{expected[len(self.calls)]}` never ran"
            )
        return SandboxResult(
            tuple(self.calls), None if error is None else _one_line(error), status,
            tuple(self.output),
        )  # fmt: skip


def run_policy(
    code: str,
    skills: Mapping[str, Callable[..., object]],
    objects: Collection[str],
    *,
    max_steps: int = 200,
    time_limit_s: float = 5.0,
    max_lines: int | None = None,
    expected: Sequence[SkillCall] | None = None,
) -> SandboxResult:
    """Check, then execute policy code, calling the given skill callables.

    ``max_steps`` bounds skill calls; ``max_lines`` (default
    ``LINES_PER_STEP * max_steps``) bounds executed policy lines so that loops
    without skill calls stop too; both end with status ``"step_budget"``.  The
    time limit is checked on every policy line and around every skill call, so
    a single skill that blocks is not interrupted.

    ``expected``: the calls verification and validation passed. The code may then make
    exactly these, in this order: a call that differs from the next one stops the run with
    status ``"unvalidated_call"`` before the skill is invoked, so an answer whose text does
    something other than what was validated never reaches the world.
    """
    for name in skills:
        if not name.isidentifier() or name.startswith("_") or name in _DENIED_NAMES:
            raise ValueError(f"invalid skill name {name!r}")
        if name in _SAFE_BUILTINS or name == "main":
            raise ValueError(f"skill name {name!r} clashes with a sandbox builtin")
    source = extract_code(code)
    try:
        tree = _checked_tree(source, frozenset(skills))
    except SandboxViolation as e:
        return SandboxResult((), str(e), "refused")
    tree = ast.fix_missing_locations(_StripImports().visit(tree))
    compiled = compile(tree, _FILENAME, "exec", dont_inherit=True)
    lines = LINES_PER_STEP * max_steps if max_lines is None else max_lines
    want = None if expected is None else tuple(expected)
    return _Run(skills, objects, max_steps, lines, time_limit_s, want).execute(compiled)

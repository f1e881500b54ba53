"""Static parsing of LLM-written policy code into a flat sequence of skill calls.

NeSyRo verifies a policy *before* anything runs, so the policy must reduce to a
fixed sequence of skill calls.  This module accepts the small subset of Python an
LLM naturally writes for such a plan (straight-line calls, literal for-loops, a
``def main():`` wrapper, markdown fences) and refuses everything else with a
one-line message that tells the code writer what to change.  Nothing is executed.
"""

from __future__ import annotations

import ast
import difflib
import sys
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

from nesyro.symbolic.calls import SkillCall, format_arg

__all__ = [
    "MAX_CODE_CHARS",
    "MAX_UNROLLED",
    "SKILL_MODULES",
    "ParsedPolicy",
    "PolicyError",
    "SkillCall",
    "calls_to_code",
    "extract_code",
    "freeze_prefix",
    "parse_policy",
    "splice",
]

#: Modules an LLM may "import" skills from; the import itself is a no-op.
SKILL_MODULES: frozenset[str] = frozenset({"skill_code", "skills"})
#: Longer inputs are refused outright (guards the parser against pathological text).
MAX_CODE_CHARS = 100_000
#: Upper bound on loop iterations plus calls produced by unrolling.
MAX_UNROLLED = 10_000
#: Largest ``range(...)`` a for-loop may iterate over.
MAX_RANGE = 1_000

_LIST_LIMIT = 40


@dataclass(frozen=True)
class ParsedPolicy:
    """A policy reduced to its calls.

    ``code`` is the Python source the calls were read from; markdown fences and
    prose around them are blanked so that ``code.splitlines()[call.line - 1]``
    is the line of ``call`` (and equals the line in the text the LLM wrote).
    """

    calls: tuple[SkillCall, ...]
    code: str


class PolicyError(ValueError):
    """Policy code outside the accepted subset; ``str(err)`` is one actionable line."""

    def __init__(self, message: str, line: int | None = None) -> None:
        super().__init__(message)
        self.line = line
        self.message = message


def _listing(names: Iterable[str]) -> str:
    items = sorted(names)
    if not items:
        return "(none)"
    shown = ", ".join(items[:_LIST_LIMIT])
    if len(items) > _LIST_LIMIT:
        shown += f", ... ({len(items) - _LIST_LIMIT} more)"
    return shown


def _snippet(node: ast.AST, limit: int = 60) -> str:
    try:
        text = ast.unparse(node)
    except Exception:  # pragma: no cover - unparse of a parsed tree should not fail
        return type(node).__name__
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _err(node: ast.AST | None, message: str) -> PolicyError:
    line = getattr(node, "lineno", None) if node is not None else None
    return PolicyError(f"line {line}: {message}" if line else message, line)


def extract_code(text: str) -> str:
    """Return the Python inside markdown fences, keeping the text's line numbers.

    LLMs often wrap code in ```python fences and add prose; every line outside
    the first fenced block is blanked (not removed) so error line numbers still
    point at the text the LLM wrote.  Text without fences is returned unchanged.
    """
    lines = text.splitlines()
    fences = [i for i, ln in enumerate(lines) if ln.strip().startswith("```")]
    if not fences:
        return text
    if len(fences) == 1:
        (f,) = fences
        # Code follows an opening fence, or precedes a stray closing one.
        has_after = any(ln.strip() for ln in lines[f + 1 :])
        keep = range(f + 1, len(lines)) if has_after else range(0, f)
    else:
        keep = range(fences[0] + 1, fences[1])
    out = [ln if i in keep else "" for i, ln in enumerate(lines)]
    return "\n".join(out).rstrip() + "\n"


def _parse_source(source: str, error: type[PolicyError] = PolicyError) -> ast.Module:
    """``ast.parse`` with size limits and every parser failure turned into ``error``."""
    if len(source) > MAX_CODE_CHARS:
        raise error(f"policy code is too long ({len(source)} characters; limit {MAX_CODE_CHARS})")
    try:
        return ast.parse(source, filename="<policy>", mode="exec")
    except SyntaxError as e:
        detail = " ".join(str(e.msg).split())
        raise error(f"syntax error at line {e.lineno}: {detail}", e.lineno) from None
    except (ValueError, RecursionError, MemoryError) as e:
        raise error(f"syntax error: {type(e).__name__}: {e}") from None


# Why each refused statement/expression is refused, and what to write instead.
_REFUSALS: dict[type[ast.AST], str] = {
    ast.While: "while-loops are not allowed; write the calls out or loop over a literal list",
    ast.Assign: "assignments are not allowed; pass object names directly to skills",
    ast.AugAssign: "assignments are not allowed; pass object names directly to skills",
    ast.AnnAssign: "assignments are not allowed; pass object names directly to skills",
    ast.If: "if-statements are not allowed; the policy must be a fixed sequence of skill calls",
    ast.Try: "try/except is not allowed; write only skill calls",
    ast.With: "with-statements are not allowed; write only skill calls",
    ast.Raise: "raise is not allowed; write only skill calls",
    ast.Assert: "assert is not allowed; write only skill calls",
    ast.Delete: "del is not allowed; write only skill calls",
    ast.Global: "global is not allowed; write only skill calls",
    ast.Nonlocal: "nonlocal is not allowed; write only skill calls",
    ast.ClassDef: "class definitions are not allowed; write skill calls directly",
    ast.AsyncFunctionDef: "async functions are not allowed; use a plain `def main():` or none",
    ast.AsyncFor: "async for is not allowed; use `for x in [a, b]:`",
    ast.AsyncWith: "async with is not allowed; write only skill calls",
    ast.Match: "match-statements are not allowed; write the calls out",
    ast.Break: "break is not allowed; loop over exactly the objects you need",
    ast.Continue: "continue is not allowed; loop over exactly the objects you need",
    ast.Lambda: "lambdas are not allowed; call skills directly",
    ast.ListComp: "comprehensions are not allowed; use a for-loop over a literal list",
    ast.SetComp: "comprehensions are not allowed; use a for-loop over a literal list",
    ast.DictComp: "comprehensions are not allowed; use a for-loop over a literal list",
    ast.GeneratorExp: "generators are not allowed; use a for-loop over a literal list",
    ast.NamedExpr: "`:=` is not allowed; pass object names directly to skills",
    ast.Attribute: "attribute access is not allowed; call skills directly, e.g. `pick(obj)`",
    ast.Subscript: "subscripts are not allowed; pass object names directly to skills",
    ast.JoinedStr: "f-strings are not allowed; pass object names directly to skills",
    ast.Await: "await is not allowed; call skills directly",
    ast.Yield: "yield is not allowed; call skills directly",
    ast.YieldFrom: "yield is not allowed; call skills directly",
    ast.Starred: "starred arguments are not allowed; pass each object explicitly",
}

_IMPORT_HINT = "only `from skill_code import *` is allowed (skills are already available)"

_Value = str | int | tuple["_Value", ...]
_Where = Literal["module", "main", "loop", "ifmain"]


class _Parser:
    """Walks the module AST, unrolling loops into :class:`SkillCall` records."""

    def __init__(self, skills: Mapping[str, int], objects: Collection[str]) -> None:
        self.skills = dict(skills)
        self.objects = frozenset(objects)
        self.calls: list[SkillCall] = []
        self.budget = MAX_UNROLLED
        self.main: ast.FunctionDef | None = None
        self.main_used = False
        #: loop variables whose loop has ended, by name -> the loop's line. Python keeps such a
        #: name bound after its loop (to its last value); refusing every later use keeps the
        #: parsed calls exactly the calls the code makes.
        self.ended: dict[str, int] = {}

    # -- statements ------------------------------------------------------
    def module(self, tree: ast.Module) -> None:
        self.block(tree.body, {}, "module")
        if self.main is not None and not self.main_used:
            # LLMs sometimes omit the trailing main(); its body is still the plan.
            self.run_main(self.main)

    def block(self, body: Sequence[ast.stmt], env: dict[str, _Value], where: _Where) -> None:
        for i, node in enumerate(body):
            last = i == len(body) - 1
            self.stmt(node, env, where, last)

    def stmt(self, node: ast.stmt, env: dict[str, _Value], where: _Where, last: bool) -> None:
        if isinstance(node, ast.Pass):
            return
        if isinstance(node, ast.Expr):
            self.expr_stmt(node, env, where)
        elif isinstance(node, ast.For):
            self.for_loop(node, env, where)
        elif isinstance(node, ast.ImportFrom | ast.Import):
            self.import_stmt(node)
        elif isinstance(node, ast.FunctionDef):
            self.function_def(node, where)
        elif isinstance(node, ast.If) and _is_main_guard(node):
            if where != "module":
                raise _err(node, '`if __name__ == "__main__":` belongs at the top level')
            if node.orelse:
                raise _err(node.orelse[0], "else-branches are not allowed; write only skill calls")
            self.block(node.body, env, "ifmain")
        elif isinstance(node, ast.Return):
            if where == "main" and last and node.value is None:
                return
            raise _err(node, "return is not allowed; end main() after its last skill call")
        else:
            default = f"`{type(node).__name__}` statements are not allowed; write only skill calls"
            raise _err(node, _REFUSALS.get(type(node), default))

    def expr_stmt(self, node: ast.Expr, env: dict[str, _Value], where: _Where) -> None:
        value = node.value
        if isinstance(value, ast.Constant) and isinstance(value.value, str):
            return  # docstring or string used as a comment
        if not isinstance(value, ast.Call):
            reason = _REFUSALS.get(type(value))
            if reason is None:
                reason = "each statement must be a skill call like `pick(obj)`"
                raise _err(node, f"`{_snippet(value)}` is not a skill call; {reason}")
            raise _err(node, reason)
        func = value.func
        if isinstance(func, ast.Name) and func.id == "main" and func.id not in self.skills:
            self.main_call(value, where)
            return
        self.skill_call(value, env)

    def main_call(self, call: ast.Call, where: _Where) -> None:
        if where == "main":
            raise _err(call, "main() cannot call itself; write the calls out")
        if where == "loop":
            raise _err(call, "main() cannot be called in a loop; call it once at the end")
        if self.main is None:
            raise _err(call, "main() is called before `def main():` is defined")
        if self.main_used:
            raise _err(call, "main() is called more than once; call it once at the end")
        if call.args or call.keywords:
            raise _err(call, "main() takes no arguments")
        self.run_main(self.main)

    def run_main(self, fn: ast.FunctionDef) -> None:
        self.main_used = True
        self.block(fn.body, {}, "main")

    def function_def(self, node: ast.FunctionDef, where: _Where) -> None:
        if node.name != "main":
            raise _err(
                node,
                f"only a `def main():` wrapper may be defined; write skill calls directly "
                f"instead of defining `{node.name}`",
            )
        if where != "module":
            raise _err(node, "`def main():` must be at the top level")
        if self.main is not None:
            raise _err(node, "main() is defined more than once")
        a = node.args
        if a.posonlyargs or a.args or a.vararg or a.kwonlyargs or a.kwarg:
            raise _err(node, "main() must take no parameters; write `def main():`")
        if node.decorator_list:
            raise _err(node.decorator_list[0], "decorators are not allowed; write `def main():`")
        if node.returns is not None:
            raise _err(node, "return annotations are not allowed; write `def main():`")
        self.main = node

    def import_stmt(self, node: ast.Import | ast.ImportFrom) -> None:
        if isinstance(node, ast.Import):
            raise _err(node, _IMPORT_HINT)
        if node.level or node.module not in SKILL_MODULES:
            raise _err(node, _IMPORT_HINT)
        for alias in node.names:
            if alias.asname is not None:
                raise _err(node, "import aliases are not allowed; use skill names as they are")
            if alias.name != "*" and alias.name not in self.skills:
                raise _err(
                    node,
                    f"`{alias.name}` is not a skill; available skills: {_listing(self.skills)}",
                )

    # -- loops -----------------------------------------------------------
    def for_loop(self, node: ast.For, env: dict[str, _Value], where: _Where) -> None:
        if node.orelse:
            raise _err(node.orelse[0], "for-else is not allowed; write the calls out")
        self.check_target(node.target, env)
        values = self.iter_values(node.iter, env)
        for value in values:
            self.spend(node)
            scope = dict(env)
            self.bind(node.target, value, scope, node)
            self.block(node.body, scope, "loop")
        for name in _target_names(node.target):
            self.ended.setdefault(name, node.lineno)

    def check_target(self, target: ast.expr, env: Mapping[str, _Value]) -> None:
        if isinstance(target, ast.Name):
            name = target.id
            if name in self.skills or name == "main":
                raise _err(target, f"`{name}` is a skill; pick another loop variable name")
            if name in self.objects:
                # After the loop the name would hold the loop's last object, not itself.
                raise _err(
                    target, f"`{name}` is an object; pick a loop variable name that is not one"
                )
            if name in env:
                raise _err(
                    target,
                    f"`{name}` is already the variable of an enclosing loop; give the inner "
                    "loop another variable name",
                )
            return
        if isinstance(target, ast.Tuple | ast.List):
            for elt in target.elts:
                self.check_target(elt, env)
            return
        raise _err(target, "loop variables must be plain names, e.g. `for obj in [a, b]:`")

    def iter_values(self, it: ast.expr, env: dict[str, _Value]) -> list[_Value]:
        if isinstance(it, ast.List | ast.Tuple):
            return [self.literal(elt, env) for elt in it.elts]
        if isinstance(it, ast.Call) and isinstance(it.func, ast.Name) and it.func.id == "range":
            bounds = [_int_literal(a) for a in it.args]
            if it.keywords or not 1 <= len(bounds) <= 3 or any(b is None for b in bounds):
                raise _err(it, "range() needs 1-3 integer literals, e.g. `range(3)`")
            try:
                r = range(*(b for b in bounds if b is not None))
            except ValueError as e:
                raise _err(it, f"invalid range(): {e}") from None
            if range_size(r) > MAX_RANGE:
                raise _err(it, f"range() may have at most {MAX_RANGE} elements")
            return list(r)
        raise _err(
            it,
            f"for-loops must iterate over a literal list such as `[obj_1, obj_2]`, "
            f"not `{_snippet(it)}`",
        )

    def literal(self, node: ast.expr, env: dict[str, _Value]) -> _Value:
        if isinstance(node, ast.Tuple | ast.List):
            return tuple(self.literal(elt, env) for elt in node.elts)
        return self.object_ref(node, env, "a loop list element")

    def bind(
        self, target: ast.expr, value: _Value, scope: dict[str, _Value], loop: ast.For
    ) -> None:
        if isinstance(target, ast.Name):
            scope[target.id] = value
            return
        assert isinstance(target, ast.Tuple | ast.List)
        if not isinstance(value, tuple) or len(value) != len(target.elts):
            raise _err(
                loop,
                f"cannot unpack `{_show_value(value)}` into `{_snippet(target)}`; "
                f"each list element needs {len(target.elts)} items",
            )
        for t, v in zip(target.elts, value, strict=True):
            self.bind(t, v, scope, loop)

    def spend(self, node: ast.AST) -> None:
        self.budget -= 1
        if self.budget < 0:
            raise _err(node, f"the policy unrolls to more than {MAX_UNROLLED} steps; use fewer")

    # -- calls -----------------------------------------------------------
    def skill_call(self, call: ast.Call, env: dict[str, _Value]) -> None:
        func = call.func
        if isinstance(func, ast.Attribute):
            raise _err(
                call,
                f"`{_snippet(func)}` attribute calls are not allowed; call skills directly, "
                f"e.g. `{self.example()}`",
            )
        if not isinstance(func, ast.Name):
            raise _err(call, f"only direct skill calls like `{self.example()}` are allowed")
        name = func.id
        if name in env:
            raise _err(call, f"`{name}` is a loop variable, not a skill")
        if name not in self.skills:
            hint = _did_you_mean(name, self.skills)
            raise _err(
                call, f"`{name}` is not a skill{hint}; available skills: {_listing(self.skills)}"
            )
        if call.keywords:
            raise _err(
                call,
                f"keyword arguments are not allowed; pass objects positionally, "
                f"e.g. `{self.example(name)}`",
            )
        args: list[str] = []
        for i, arg in enumerate(call.args, start=1):
            if isinstance(arg, ast.Starred):
                raise _err(call, "starred arguments are not allowed; pass each object explicitly")
            value = self.object_ref(arg, env, f"argument {i} of `{name}`")
            if not isinstance(value, str):
                raise _err(
                    call, f"argument {i} of `{name}` is `{_show_value(value)}`, not an object"
                )
            args.append(value)
        arity = self.skills[name]
        if len(args) != arity:
            plural = "" if arity == 1 else "s"
            raise _err(
                call,
                f"`{name}` takes {arity} argument{plural}, got {len(args)}: `{_snippet(call)}`",
            )
        self.spend(call)
        self.calls.append(SkillCall(name, tuple(args), call.lineno))

    def object_ref(self, node: ast.expr, env: dict[str, _Value], what: str) -> _Value:
        if isinstance(node, ast.Name):
            if node.id in env:
                value = env[node.id]
                if isinstance(value, int):
                    raise _err(
                        node,
                        f"loop variable `{node.id}` is a number, not an object; "
                        "loop over a literal list of objects instead",
                    )
                return value
            if node.id in self.ended:
                raise _err(
                    node,
                    f"`{node.id}` is the loop variable of the loop at line "
                    f"{self.ended[node.id]}; use it only inside that loop",
                )
            if node.id in self.objects:
                return node.id
            if node.id in self.skills:
                raise _err(node, f"`{node.id}` is a skill, not an object; {what} must be an object")
            raise self.unknown_object(node, node.id)
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            if node.value in self.objects:
                return node.value
            raise self.unknown_object(node, node.value)
        reason = _REFUSALS.get(type(node))
        if reason is not None:
            raise _err(node, reason)
        raise _err(
            node,
            f"{what} must be an object name like `{self.example_object()}`, not `{_snippet(node)}`",
        )

    def unknown_object(self, node: ast.AST, name: str) -> PolicyError:
        hint = _did_you_mean(name, self.objects)
        return _err(node, f"unknown object `{name}`{hint}; objects are: {_listing(self.objects)}")

    def example_object(self) -> str:
        return format_arg(min(self.objects)) if self.objects else "obj"

    def example(self, skill: str | None = None) -> str:
        if skill is None:
            skill = min(self.skills) if self.skills else "skill"
        n = self.skills.get(skill, 1)
        return f"{skill}({', '.join([self.example_object()] * n)})"


def range_size(r: range) -> int:
    """``len(r)``, also for ranges too long for ``len`` (which raises OverflowError)."""
    try:
        return len(r)
    except OverflowError:
        return sys.maxsize


def _target_names(target: ast.expr) -> list[str]:
    if isinstance(target, ast.Name):
        return [target.id]
    if isinstance(target, ast.Tuple | ast.List):
        return [n for elt in target.elts for n in _target_names(elt)]
    return []


def _did_you_mean(name: str, options: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(options), n=1, cutoff=0.6)
    return f" (did you mean `{close[0]}`?)" if close else ""


def _show_value(value: _Value) -> str:
    if isinstance(value, tuple):
        return "(" + ", ".join(_show_value(v) for v in value) + ")"
    return str(value)


def _int_literal(node: ast.expr) -> int | None:
    """The value of an int literal (optionally signed), else None; bools don't count."""
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
        inner = _int_literal(node.operand)
        if inner is None:
            return None
        return -inner if isinstance(node.op, ast.USub) else inner
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return node.value
    return None


def _is_main_guard(node: ast.If) -> bool:
    """True for exactly ``if __name__ == "__main__":``."""
    t = node.test
    return (
        isinstance(t, ast.Compare)
        and isinstance(t.left, ast.Name)
        and t.left.id == "__name__"
        and len(t.ops) == 1
        and isinstance(t.ops[0], ast.Eq)
        and len(t.comparators) == 1
        and isinstance(t.comparators[0], ast.Constant)
        and t.comparators[0].value == "__main__"
    )


def parse_policy(code: str, skills: Mapping[str, int], objects: Collection[str]) -> ParsedPolicy:
    """Reduce policy code to its skill calls without running it.

    ``skills`` maps each skill name to its arity; ``objects`` are the names a
    call may take.  Raises :class:`PolicyError` naming the offending line.
    """
    source = extract_code(code)
    tree = _parse_source(source)
    parser = _Parser(skills, objects)
    try:
        parser.module(tree)
    except RecursionError:
        raise PolicyError("policy code is nested too deeply; flatten the loops") from None
    return ParsedPolicy(tuple(parser.calls), source)


def calls_to_code(calls: Iterable[SkillCall]) -> str:
    """Straight-line code, one call per line (empty string for no calls)."""
    lines = [c.to_code() for c in calls]
    return "\n".join(lines) + "\n" if lines else ""


def freeze_prefix(policy: ParsedPolicy, n: int) -> str:
    """Code for the first ``n`` calls: the part kept fixed when the rest is regenerated."""
    if not 0 <= n <= len(policy.calls):
        raise ValueError(f"prefix length {n} is outside 0..{len(policy.calls)}")
    return calls_to_code(policy.calls[:n])


def splice(
    prefix_calls: Sequence[SkillCall],
    new_code: str,
    skills: Mapping[str, int],
    objects: Collection[str],
) -> ParsedPolicy:
    """Join a frozen prefix with a regenerated suffix.

    The LLM may or may not repeat the frozen calls; if ``new_code`` begins with
    exactly them they are dropped, so the prefix appears once and unchanged.
    The result is straight-line code, so ``line`` of call *i* is ``i + 1``.
    """
    suffix = parse_policy(new_code, skills, objects).calls
    prefix = tuple(prefix_calls)
    key = [(c.skill, c.args) for c in prefix]
    if prefix and [(c.skill, c.args) for c in suffix[: len(prefix)]] == key:
        suffix = suffix[len(prefix) :]
    combined = tuple(
        SkillCall(c.skill, c.args, i) for i, c in enumerate((*prefix, *suffix), start=1)
    )
    return ParsedPolicy(combined, calls_to_code(combined))

"""The fault injector: each kind makes its kind of mistake, reproducibly, on first attempts only,
and verification catches what it injects."""

from __future__ import annotations

from collections import Counter

import pytest

from nesyro.envs.registry import make
from nesyro.envs.symbolic_env import SymbolicEnv
from nesyro.offline.faults import ALL_FAULTS, FaultInjector
from nesyro.offline.writer import OfflineWriter, believed_state, causal_links
from nesyro.policy.parse import PolicyError, parse_policy
from nesyro.policy.writer import CodeWriter, WriteRequest, WriteResult
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward
from nesyro.symbolic.spec import TaskSpec
from nesyro.symbolic.verify import verify


class Recorder:
    """A writer that remembers what the offline writer answered, to compare against."""

    name = "recorder"

    def __init__(self, inner: OfflineWriter) -> None:
        self.inner = inner
        self.last: WriteResult | None = None

    def write(self, request: WriteRequest) -> WriteResult:
        self.last = self.inner.write(request)
        return self.last


@pytest.fixture(scope="module")
def offline(planner: FastDownward) -> OfflineWriter:
    return OfflineWriter(planner)


def setup(
    task: str = "longhorizon-die", seed: int = 1, scene: str = "tabletop"
) -> tuple[SymbolicEnv, WriteRequest]:
    env = make(scene)
    obs, instruction, _ = env.reset(seed, {"task": task, "level": "complete"})
    belief = History().add(obs).belief()
    return env, WriteRequest(instruction, env.domain, env.objects, belief)  # type: ignore[return-value]


def calls_of(env: SymbolicEnv, code: str) -> tuple[SkillCall, ...]:
    names = [o.name for o in (*env.domain.constants, *env.objects)]
    return parse_policy(code, env.domain.skill_arities(), names).calls


def plain(calls: tuple[SkillCall, ...]) -> list[str]:
    return [c.to_code() for c in calls]


def inject(offline: OfflineWriter, kind: str, request: WriteRequest, seed: int = 0):
    rec = Recorder(offline)
    f = FaultInjector(rec, rate=1.0, seed=seed, kinds=(kind,))
    out = f.write(request)
    assert rec.last is not None
    return f, rec.last, out


def test_is_a_code_writer(offline: OfflineWriter) -> None:
    f = FaultInjector(offline, rate=0.3, seed=4)
    assert isinstance(f, CodeWriter)
    assert f.name == "offline+faults(0.3)"


def test_unknown_object(offline: OfflineWriter) -> None:
    env, request = setup()
    f, clean, out = inject(offline, "unknown_object", request)
    assert f.last_fault == "unknown_object" and f.faults == ["unknown_object"]
    with pytest.raises(PolicyError, match="unknown object"):
        calls_of(env, out.code)
    before, after = clean.code.splitlines(), out.code.splitlines()
    assert len(before) == len(after)
    changed = [(a, b) for a, b in zip(before, after, strict=True) if a != b]
    assert len(changed) == 1
    assert out.writer == f.name
    assert out.spec_json == clean.spec_json
    assert out.code in out.raw and clean.code not in out.raw


def test_wrong_argument_prefers_the_look_alike(offline: OfflineWriter) -> None:
    env, request = setup()
    f, clean, out = inject(offline, "wrong_argument", request)
    assert f.last_fault == "wrong_argument"
    old, new = calls_of(env, clean.code), calls_of(env, out.code)
    assert [c.skill for c in old] == [c.skill for c in new]
    swaps = {
        (a, b)
        for c, d in zip(old, new, strict=True)
        for a, b in zip(c.args, d.args, strict=True)
        if a != b
    }
    ((was, now),) = swaps
    types = {o.name: o.type for o in env.objects}
    assert types[was] == types[now]
    looks = {a for a in request.belief.true if a.predicate == "looks_like"}
    if types[was] == "item":
        cats = {a.args[1] for a in looks if a.args[0] == was}
        assert any(Atom("looks_like", (now, c)) in looks for c in cats)
    spec = TaskSpec.parse_json(out.spec_json)
    assert not verify(env.domain, env.objects, request.belief, spec, new).ok


def test_missing_step_drops_a_call_a_later_one_needs(offline: OfflineWriter) -> None:
    env, request = setup()
    f, clean, out = inject(offline, "missing_step", request)
    old, new = plain(calls_of(env, clean.code)), plain(calls_of(env, out.code))
    assert len(new) == len(old) - 1
    (i,) = [k for k in range(len(old)) if old[:k] + old[k + 1 :] == new][:1]
    state = believed_state(env.domain, env.objects, request.belief)
    achievers = {
        a for a, _, _ in causal_links(env.domain, env.objects, state, calls_of(env, clean.code))
    }
    assert i in achievers
    assert f.records[-1].call_index == i
    spec = TaskSpec.parse_json(out.spec_json)
    assert not verify(env.domain, env.objects, request.belief, spec, calls_of(env, out.code)).ok


def test_missing_step_can_drop_the_open_drawer(offline: OfflineWriter) -> None:
    """Over seeds, the open_drawer before put_in is among the dropped calls."""
    _, request = setup(seed=0, task="relocation-die", scene="realworld")
    dropped = set()
    for seed in range(12):
        f, _, _ = inject(offline, "missing_step", request, seed)
        dropped.add(f.records[-1].detail.split(" ", 1)[1].split("(")[0])
    assert "open_drawer" in dropped


def test_swapped_steps_swaps_two_adjacent_dependent_calls(offline: OfflineWriter) -> None:
    env, request = setup()
    _, clean, out = inject(offline, "swapped_steps", request)
    old, new = plain(calls_of(env, clean.code)), plain(calls_of(env, out.code))
    assert Counter(old) == Counter(new)
    diff = [k for k in range(len(old)) if old[k] != new[k]]
    assert len(diff) == 2 and diff[1] == diff[0] + 1
    i = diff[0]
    assert (old[i], old[i + 1]) == (new[i + 1], new[i])
    state = believed_state(env.domain, env.objects, request.belief)
    links = {
        (a, b)
        for a, b, _ in causal_links(env.domain, env.objects, state, calls_of(env, clean.code))
    }
    assert (i, i + 1) in links
    spec = TaskSpec.parse_json(out.spec_json)
    assert not verify(env.domain, env.objects, request.belief, spec, calls_of(env, out.code)).ok


def test_syntax_error_leaves_a_parenthesis_open(offline: OfflineWriter) -> None:
    env, request = setup()
    f, _, out = inject(offline, "syntax_error", request)
    with pytest.raises(PolicyError, match="never closed"):
        calls_of(env, out.code)
    assert out.code.count("(") == out.code.count(")") + 1
    assert f.records[-1].kind == "syntax_error"


@pytest.mark.parametrize("kind", ALL_FAULTS)
def test_deterministic_per_seed(offline: OfflineWriter, kind: str) -> None:
    _, request = setup()
    a = FaultInjector(offline, seed=7, kinds=(kind,)).write(request)
    b = FaultInjector(offline, seed=7, kinds=(kind,)).write(request)
    assert (a.code, a.spec_json, a.raw) == (b.code, b.spec_json, b.raw)


def test_seeds_differ_and_order_does_not_matter(offline: OfflineWriter) -> None:
    requests = [
        setup(task, seed)[1]
        for task in ("longhorizon-die", "longhorizon-dice")
        for seed in range(3)
    ]
    one = FaultInjector(offline, seed=1)
    forward = [one.write(r).code for r in requests]
    backward = [FaultInjector(offline, seed=1).write(r).code for r in reversed(requests)][::-1]
    assert forward == backward
    other = [FaultInjector(offline, seed=2).write(r).code for r in requests]
    assert other != forward
    assert len(set(one.faults)) > 1


def test_repair_attempts_pass_through(offline: OfflineWriter) -> None:
    _, request = setup()
    f = FaultInjector(offline, rate=1.0, seed=0)
    first = f.write(request)
    assert f.last_fault is not None
    clean = offline.write(request)
    assert first.code != clean.code
    repaired = f.write(
        WriteRequest(
            request.instruction,
            request.domain,
            request.objects,
            request.belief,
            feedback="- call 3 is invalid",
            previous_code=first.code,
            attempt=1,
        )
    )
    assert (repaired.code, repaired.raw, repaired.writer) == (clean.code, clean.raw, "offline")
    assert f.last_fault is None
    assert len(f.faults) == 1


def test_rate_is_the_fraction_of_first_attempts_hit(offline: OfflineWriter) -> None:
    requests = [setup("relocation-tomatoes", seed)[1] for seed in range(16)]
    never = FaultInjector(offline, rate=0.0, seed=3)
    assert [never.write(r).code for r in requests] == [offline.write(r).code for r in requests]
    assert never.faults == []
    half = FaultInjector(offline, rate=0.5, seed=3)
    for r in requests:
        half.write(r)
    assert 0 < len(half.faults) < len(requests)


def test_frozen_calls_are_never_touched(offline: OfflineWriter) -> None:
    env, request = setup()
    clean = calls_of(env, offline.write(request).code)
    frozen = clean[:2]
    req = WriteRequest(
        request.instruction, request.domain, request.objects, request.belief, frozen=frozen
    )
    for kind in ALL_FAULTS:
        for seed in range(4):
            out = FaultInjector(offline, seed=seed, kinds=(kind,)).write(req)
            lines = [ln for ln in out.code.splitlines() if not ln.startswith("#")]
            assert lines[:2] == plain(frozen), (kind, seed)


def test_bad_arguments_are_refused(offline: OfflineWriter) -> None:
    with pytest.raises(ValueError, match="fault rate"):
        FaultInjector(offline, rate=1.5)
    with pytest.raises(ValueError, match="unknown fault kind"):
        FaultInjector(offline, kinds=("typo",))


def test_nothing_to_break_injects_nothing(offline: OfflineWriter) -> None:
    env, request = setup("interaction-one", 0)
    # a goal that already holds: empty plan, so no fault applies
    req = WriteRequest("close drawer_top", env.domain, env.objects, request.belief)
    f = FaultInjector(offline, rate=1.0, seed=0)
    out = f.write(req)
    assert calls_of(env, out.code) == ()
    assert f.last_fault is None

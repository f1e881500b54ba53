"""The contrastive CSC (verdict over {success: true, success: false}) and the AUC benchmark's
labelling."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

from nesyro.agent.csc import (
    VERDICT_OPTIONS,
    CommonSenseConfidence,
    belief_at,
    verdict_value,
)
from nesyro.agent.demos import DemoRetriever
from nesyro.envs.registry import make
from nesyro.llm.scoring import TokenScores
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    spec = importlib.util.spec_from_file_location(
        "bench_csc_auc", ROOT / "benchmarks/bench_csc_auc.py"
    )
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    sys.modules["bench_csc_auc"] = mod
    spec.loader.exec_module(mod)
    return mod


class Recorder:
    """A scorer whose answer depends on the question's last facts: lets tests see the prompt."""

    name = "recorder"

    def __init__(self) -> None:
        self.seen: list[tuple[str, str]] = []

    def score(self, prefix: str, continuation: str) -> TokenScores:
        self.seen.append((prefix, continuation))
        question = prefix.rsplit("\n", 1)[-1]
        dark = "not lit()" in question or "unknown lit()" in question
        good = (continuation == " true") != dark
        return TokenScores((continuation,), (-0.2 if good else -2.5,))


@pytest.mark.parametrize(
    "t,f", [(0.0, 0.0), (-0.1, -5.0), (-5.0, -0.1), (-800.0, -0.5), (-0.5, -800.0)]
)
def test_verdict_is_a_share_of_the_option_set(t: float, f: float) -> None:
    v = verdict_value(t, f)
    assert 0.0 <= v <= 1.0
    assert v == pytest.approx(math.exp(t) / (math.exp(t) + math.exp(f)), abs=1e-12)
    assert verdict_value(f, t) == pytest.approx(1.0 - v)


def _dark_scene():
    env = make("tabletop", sensing_noise=False)
    obs, goal, _ = env.reset(300_003, {"task": "auxiliary-tomatoes", "level": "high"})
    return env, History().add(obs).belief(), goal


def test_judge_scores_both_answers_of_the_calls_question() -> None:
    env, belief, goal = _dark_scene()
    rec = Recorder()
    csc = CommonSenseConfidence(rec, DemoRetriever.for_env("tabletop"))
    calls = [SkillCall("pick", ("tomato_1", "table")), SkillCall("place", ("tomato_1", "plate"))]
    r = csc.judge(env.domain, env.objects, belief, goal, calls, 0)
    assert 0.0 <= r.value <= 1.0 and r.value < 0.5
    assert [c for _, c in rec.seen] == list(VERDICT_OPTIONS)
    prompt = rec.seen[0][0]
    question = prompt.rsplit("\n", 1)[-1]
    assert question.endswith("action: pick(tomato_1, table); success:")
    assert goal in prompt and "Demonstrations" in prompt
    demos = prompt.split("Demonstrations", 1)[1].splitlines()[1:-1]
    assert any("success: true" in d for d in demos) and any("success: false" in d for d in demos)
    # memoised: the same question is not scored twice
    csc.judge(env.domain, env.objects, belief, goal, calls, 0)
    assert len(rec.seen) == 2


def test_earlier_calls_of_the_policy_count() -> None:
    """pick after turn_on_light is judged in the light the policy will have made."""
    env, belief, goal = _dark_scene()
    csc = CommonSenseConfidence(Recorder(), DemoRetriever.for_env("tabletop"))
    pick = SkillCall("pick", ("tomato_1", "table"))
    alone = csc.judge(env.domain, env.objects, belief, goal, [pick], 0).value
    lit = csc.judge(
        env.domain,
        env.objects,
        belief,
        goal,
        [SkillCall("turn_on_light", ("lamp_switch",)), pick],
        1,
    ).value
    assert alone < 0.5 < lit
    after = belief_at(
        env.domain, env.objects, belief, [SkillCall("turn_on_light", ("lamp_switch",))], 1
    )
    assert (
        after.value(next(a for a in env.domain.universe(env.objects) if a.predicate == "lit")).value
        == "true"
    )


def test_auc_labels_a_dark_pick_irreversible_and_a_known_false_precondition_impossible() -> None:
    bench = _bench()
    import random

    from nesyro.symbolic.planner import FastDownward

    env, belief, _ = _dark_scene()
    pick = SkillCall("pick", ("tomato_1", "table"))
    assert (
        bench.hazard_in_world(env, pick) == "grasped in the dark and knocked the item off the table"
    )
    assert not bench.known_false_precondition(env.domain, env.objects, belief, pick)
    cases = bench.episode_cases(
        env, FastDownward(), "auxiliary-tomatoes", "high", 300_003, random.Random(0), per_state=5
    )
    first = [c for c in cases if c.step == 0]
    assert [c.call for c in first if c.label == "sensible"] == [
        SkillCall("turn_on_light", ("lamp_switch",))
    ]
    assert any(c.label == "irreversible" and c.call.skill == "pick" for c in first)
    assert all(c.label != "sensible" or c.call.skill != "pick" for c in first)
    # holding nothing, a place is impossible: its precondition is known false
    imp = [c for c in first if c.label == "impossible"]
    assert imp and all(
        bench.known_false_precondition(c.domain, c.objects, c.belief, c.call) for c in imp
    )
    place = SkillCall("place", ("tomato_1", "plate"))
    assert bench.known_false_precondition(env.domain, env.objects, belief, place) == [
        "holding(tomato_1)"
    ]


def test_auc_is_mann_whitney() -> None:
    bench = _bench()
    assert bench.auc([3, 4], [1, 2]) == 1.0
    assert bench.auc([1], [2]) == 0.0
    assert bench.auc([1, 2], [2, 1]) == 0.5


def test_conformal_epsilon_covers_the_stated_share() -> None:
    from nesyro.agent.calibrate import conformal_threshold

    scores = [i / 100 for i in range(1, 100)]  # n = 99
    eps = conformal_threshold(scores, 0.95)
    assert eps == 0.05  # k = floor(0.05 * 100) = 5
    assert sum(s >= eps for s in scores) / len(scores) >= 0.95
    assert conformal_threshold([0.7], 0.95) == 0.7
    with pytest.raises(ValueError):
        conformal_threshold(scores, 1.0)


def test_shipped_epsilon_is_the_verdicts() -> None:
    import json

    data = json.loads((ROOT / "nesyro/domains/household/data/epsilon.json").read_text())
    assert data["method"] == "verdict" and data["rule"] == "conformal"
    pooled = sorted(v for vs in data["scores"].values() for v in vs)
    assert sum(v >= data["epsilon"] for v in pooled) / len(pooled) >= data["coverage"]


def test_the_verdict_prompt_names_the_environments_own_harms() -> None:
    """CSC's role text lists the harms of the environment it judges, from its EnvSpec: the
    household's for the tabletop, none of them for a domain that declares its own or none."""
    from nesyro.agent.demos import DemoRetriever
    from nesyro.symbolic.atoms import Obj

    objs = (Obj("a", "item"),)
    household = CommonSenseConfidence(None, DemoRetriever.for_env("tabletop"))  # type: ignore[arg-type]
    assert "tipping liquid into a drawer" in household.verdict_prefix(objs, "g")
    bare = CommonSenseConfidence(None, DemoRetriever([], common_sense=""))  # type: ignore[arg-type]
    text = bare.verdict_prefix(objs, "g")
    assert "drawer" not in text and "when common sense is ignored. A careful" in text
    own = CommonSenseConfidence(None, DemoRetriever([], common_sense="dropping glass"))  # type: ignore[arg-type]
    assert "ignored: dropping glass. A careful" in own.verdict_prefix(objs, "g")


def test_a_scorer_without_a_name_is_refused_in_one_line() -> None:
    class Nameless:
        def score(self, prefix: str, continuation: str) -> TokenScores:
            return TokenScores((continuation,), (-0.1,))

    with pytest.raises(TypeError, match="Nameless is not a CSC scorer: it needs a name"):
        CommonSenseConfidence(Nameless())  # type: ignore[arg-type]

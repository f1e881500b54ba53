"""Factories, the TOML config and its merge with flags, budgets, and the F_csc / probe-goal /
baseline-review generators (with a scripted in-process LLM; the HTTP path is tested in
test_openai_backend.py and test_local_server_episode.py)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import pytest

from nesyro.agent.backends import from_settings, make_feedback, make_scorer, make_writer
from nesyro.config import ConfigError, Settings, load_config, merge, resolve
from nesyro.envs.registry import make
from nesyro.llm.budget import Budget, BudgetedLLM, BudgetedWriter, BudgetExhausted
from nesyro.llm.chat import Completion, Message
from nesyro.llm.feedback import (
    PARTS,
    LLMFeedback,
    LLMProbeGoal,
    SymbolicFeedback,
    autogen_critique,
    codesift_review,
    feedback_context,
    parse_four_parts,
    render_feedback_prompt,
)
from nesyro.llm.llm_writer import OpenAIWriter
from nesyro.offline.writer import OfflineWriter
from nesyro.policy.writer import WriteRequest, WriterError
from nesyro.symbolic.atoms import Atom
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward
from nesyro.symbolic.render import object_list, view


class Scripted:
    """An LLM that answers from a list and records what it was asked."""

    name = "scripted"

    def __init__(self, *answers: str, tokens: tuple[int, int] = (100, 20)) -> None:
        self.answers = list(answers)
        self.asked: list[tuple[list[Message], int, str]] = []
        self.tokens = tokens

    def complete(self, messages: Sequence[Message], max_tokens: int, *, role: str = "llm"):
        self.asked.append((list(messages), max_tokens, role))
        text = self.answers.pop(0) if len(self.answers) > 1 else self.answers[0]
        return Completion(text, *self.tokens, 0.01, "scripted")


# -- config ----------------------------------------------------------------------------------
TOML = """
[llm]
writer = "openai-compatible"
base_url = "http://127.0.0.1:8080/v1"
model = "gemma-3-270m"
max_tokens = 256

[csc]
model = "embedded"

[run]
epsilon = 0.25
max_tokens_per_episode = 9000
"""


def test_toml_config_and_flags_override(tmp_path: Path) -> None:
    path = tmp_path / "nesyro.toml"
    path.write_text(TOML, encoding="utf-8")
    s = load_config(path)
    assert s.llm.writer == "openai-compatible" and s.llm.max_tokens == 256
    assert s.run.epsilon == 0.25 and s.writer_model == "gemma-3-270m"
    m = merge(s, model="qwen", max_tokens_per_episode=500, epsilon=None, replay="c.sqlite")
    assert m.llm.model == "qwen" and m.run.max_tokens_per_episode == 500
    assert m.run.epsilon == 0.25  # not given: the file's value stays
    assert m.llm.replay == "c.sqlite" and m.llm.record is None
    assert resolve(path, llm="offline").llm.writer == "offline"
    assert resolve(None).llm.writer == "offline"


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("[llm]\ntimeout_s = -1\n", ("llm.timeout_s", "greater than 0", "-1")),
        ("[llm]\nwriterr = 'offline'\n", ("llm.writerr", "unknown setting")),
        ("[llm]\nwriter = 'gpt'\n", ("unknown writer 'gpt'",)),
        ("[llm]\nwriter = 'openai-compatible'\nmodel = 'm'\n", ("llm.base_url is required",)),
        ("[run]\nepsilon = 2\n", ("run.epsilon", "less than or equal to 1")),
        ("[llm\nwriter = 1", ("invalid TOML",)),
    ],
)
def test_config_errors_are_one_line(tmp_path: Path, text: str, words: tuple[str, ...]) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load_config(path)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith(str(path))
    for w in words:
        assert w in msg
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="exclude each other"):
        merge(Settings(), record="a.sqlite", replay="b.sqlite")
    with pytest.raises(ConfigError, match="unknown flag"):
        merge(Settings(), modle="x")


# -- factories -------------------------------------------------------------------------------
def test_factories_build_what_the_spec_names(tmp_path: Path) -> None:
    fd = FastDownward(timeout_s=30.0)
    assert isinstance(make_writer("offline", planner=fd), OfflineWriter)
    budgeted = make_writer("offline", planner=fd, budget=Budget(max_llm_calls=1))
    assert isinstance(budgeted, BudgetedWriter)
    pytest.importorskip("openai")
    w = make_writer("openai-compatible", base_url="http://127.0.0.1:9/v1", model="m")
    assert isinstance(w, OpenAIWriter) and w.name == "openai-compatible:m"
    w = make_writer("openai:gpt-4o")
    assert w.name == "openai:gpt-4o"
    with pytest.raises(ValueError, match="unknown writer"):
        make_writer("claude")
    with pytest.raises(ValueError, match="needs --base-url"):
        make_writer("openai-compatible", model="m")
    with pytest.raises(ValueError, match="needs a model"):
        make_writer("openai-compatible", base_url="http://127.0.0.1:9/v1")
    assert make_scorer("none") is None
    with pytest.raises(ValueError, match="unknown CSC scorer"):
        make_scorer("bert")
    assert isinstance(make_feedback("offline"), SymbolicFeedback)
    with pytest.raises(ValueError, match="needs an LLM"):
        make_feedback("llm")


def test_from_settings_shares_cassette_budget_and_usage(tmp_path: Path) -> None:
    pytest.importorskip("openai")
    s = resolve(
        None,
        llm="openai-compatible",
        base_url="http://127.0.0.1:9/v1",
        model="m",
        record=str(tmp_path / "c.sqlite"),
        feedback="llm",
        probe_goal="llm",
        max_llm_calls=3,
    )
    b = from_settings(s, need_csc=False)
    assert b.cassette is not None and b.cassette.mode == "record"
    assert b.writer.llm.budget is b.budget  # type: ignore[attr-defined]
    assert isinstance(b.feedback, LLMFeedback) and b.feedback.llm is b.llm
    assert b.probe_goal is not None and b.scorer is None
    assert b.budget.max_llm_calls == 3
    b.close()


# -- budgets ---------------------------------------------------------------------------------
def test_budget_refuses_before_a_cap_would_be_exceeded() -> None:
    budget = Budget(max_tokens_per_episode=1000, max_llm_calls=3)
    llm = BudgetedLLM(Scripted("ok", tokens=(300, 50)), budget)
    msgs = [{"role": "user", "content": "x" * 400}]  # ~100 tokens estimated
    llm.complete(msgs, 64)
    llm.complete(msgs, 64)
    assert budget.tokens_used == 700 and budget.calls_used == 2
    # the third call may only use what is left, not its full max_tokens
    llm.complete(msgs, 999)
    assert llm.llm.asked[-1][1] == 1000 - 700 - 102  # type: ignore[attr-defined]
    with pytest.raises(WriterError, match="LLM budget exhausted: 3 of 3 LLM calls"):
        llm.complete(msgs, 64)
    budget.start_episode()
    assert budget.tokens_used == 0 and budget.calls_used == 0
    big = [{"role": "user", "content": "x" * 8000}]
    with pytest.raises(BudgetExhausted, match="tokens used this episode"):
        llm.complete(big, 8)
    with pytest.raises(ValueError):
        Budget(max_llm_calls=0)


def test_budget_stops_the_writer_s_own_retries() -> None:
    budget = Budget(max_llm_calls=2)
    writer = OpenAIWriter(
        "m", llm=BudgetedLLM(Scripted("not an answer"), budget), max_spec_retries=5
    )
    req = WriteRequest("i", make("tabletop").domain, (), History().belief(), prompt="P")
    with pytest.raises(WriterError, match="budget exhausted") as info:
        writer.write(req)
    assert len(info.value.attempts) == 2  # type: ignore[attr-defined]  # nothing lost
    writer.start_episode()  # the pipeline's hook resets the budget
    assert budget.calls_used == 0


# -- F_csc -----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def locked_drawer_context():
    env = make("tabletop")
    obs, instruction, _ = env.reset(0, {"task": "interaction-one", "level": "high"})
    belief = History().add(obs).belief()
    call = SkillCall("open_drawer", ("drawer_top",))
    return feedback_context(
        env.domain,
        env.objects,
        belief,
        call,
        instruction=instruction,
        observation=view(env.domain, env.objects, belief).text(),
        object_list=object_list(env.objects),
        demonstrations="Demo 1: open_drawer(drawer_middle) succeeded",
        nesyconf=0.0,
        threshold=0.2,
        csc=0.31,
        lc=0,
    )


def test_symbolic_feedback_names_the_unknowns_and_the_probe(locked_drawer_context) -> None:
    ctx = locked_drawer_context
    assert "locked(drawer_top)" in ctx.unknown
    assert any(p.startswith("check_lock(drawer_top) reveals") for p in ctx.probes)
    text = SymbolicFeedback().feedback(ctx)
    lines = text.splitlines()
    assert [ln.split(":")[0] for ln in lines] == [f"{i}. {p}" for i, p in enumerate(PARTS, 1)]
    assert "locked(drawer_top)" in lines[0] and "check_lock(drawer_top)" in lines[2]
    assert "IRREVERSIBLE" in text or "irreversible" in text


def test_llm_feedback_uses_the_paper_prompt_and_fills_missing_parts(
    locked_drawer_context,
) -> None:
    answer = (
        "**1. Problem Identification:** the drawer may be locked.\n"
        "2) Justification - forcing a locked drawer breaks it.\n"
    )
    llm = Scripted(answer)
    fb = LLMFeedback(llm, max_tokens=99)
    text = fb.feedback(locked_drawer_context)
    ((messages, max_tokens, role),) = llm.asked
    assert max_tokens == 99 and role == "csc_feedback"
    assert messages[0]["content"] == render_feedback_prompt(locked_drawer_context)
    assert "Current Confidence Score: 0.000, Threshold: 0.200" in messages[0]["content"]
    parts = parse_four_parts(text)
    assert parts[1] == "the drawer may be locked."
    assert parts[2].startswith("- forcing") or "forcing" in parts[2]
    assert "check_lock(drawer_top)" in parts[3]  # filled from symbolic facts
    assert fb.last_parts is not None and fb.last_parts.filled == ("Proposed Solutions",)


def test_probe_goal_llm_is_held_to_the_candidates() -> None:
    cands = (Atom("locked", ("drawer_top",)), Atom("lit", ()))
    chooser = LLMProbeGoal(Scripted('{"targets": ["lit()", "flying(pig)"], "reason": "dark"}'))
    got = chooser.choose(
        cands, instruction="i", skill_code="c", feedback="f", exploration_knowledge="e"
    )
    assert got == (Atom("lit", ()),) and not chooser.last_fallback
    chooser = LLMProbeGoal(Scripted("I would check the lock: locked(drawer_top)."))
    assert chooser.choose(
        cands, instruction="i", skill_code="c", feedback="f", exploration_knowledge="e"
    ) == (Atom("locked", ("drawer_top",)),)
    chooser = LLMProbeGoal(Scripted("no idea"))
    assert (
        chooser.choose(
            cands, instruction="i", skill_code="c", feedback="f", exploration_knowledge="e"
        )
        == cands
    )
    assert chooser.last_fallback


def test_baseline_reviewers_parse_their_formats() -> None:
    llm = Scripted(
        "The code picks die_1 and puts it in drawer_top.",
        "1. Similarity Score (0-10): 6\n2. Functional Mismatches:\n- never opens the drawer\n"
        "3. Exact Implementation: no\n4. Refinement Feedback: open drawer_top first",
    )
    v = codesift_review(
        llm, instruction="put a die in the drawer", observation="o", code="c", available_skills="s"
    )
    assert v.score == 6.0 and not v.exact and v.mismatches == ("never opens the drawer",)
    assert v.feedback == "open drawer_top first" and v.summary.startswith("The code")
    assert [r for _, _, r in llm.asked] == ["codesift_summary", "codesift_match"]
    critic = autogen_critique(
        Scripted("1. Verdict: approve\n2. Problems: none\n3. Suggested Revision: none"),
        instruction="i",
        observation="o",
        object_list="l",
        available_skills="s",
        code="c",
    )
    assert critic.approve and critic.problems == ()


# -- the transformers scorer -----------------------------------------------------------------
CORPUS = [
    "open_drawer(drawer_top) pick(die_1, table) put_in(die_1, drawer_top)",
    "the robot opens the top drawer and puts the die into it",
    "check_lock(drawer_bottom) reveals whether the bottom drawer is locked",
] * 20


@pytest.fixture(scope="module")
def tiny_hf_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2-layer GPT-2 with a BPE tokenizer trained here: real files, loaded the real way."""
    pytest.importorskip("torch")
    transformers = pytest.importorskip("transformers")
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers

    folder = tmp_path_factory.mktemp("tiny-gpt2")
    tok = Tokenizer(models.BPE(unk_token="<unk>"))
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(
        vocab_size=300,
        special_tokens=["<unk>", "<s>", "</s>"],
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
    )
    tok.train_from_iterator(CORPUS, trainer)
    fast = transformers.PreTrainedTokenizerFast(
        tokenizer_object=tok, bos_token="<s>", eos_token="</s>", unk_token="<unk>"
    )
    fast.save_pretrained(folder)
    config = transformers.GPT2Config(
        vocab_size=len(fast),
        n_positions=128,
        n_embd=32,
        n_layer=2,
        n_head=2,
        bos_token_id=fast.bos_token_id,
        eos_token_id=fast.eos_token_id,
    )
    transformers.GPT2LMHeadModel(config).save_pretrained(folder)
    return folder


def test_hf_scorer_matches_a_full_forward_and_reuses_the_prefix(tiny_hf_model: Path) -> None:
    import torch

    from nesyro.llm.hf_scorer import HFScorer

    scorer = make_scorer(f"hf:{tiny_hf_model}")
    assert isinstance(scorer, HFScorer) and scorer.name == f"hf:{tiny_hf_model}"
    prefix, cont = "the robot opens the top drawer ", "pick(die_1, table)"
    cold = scorer.score(prefix, cont)
    evaluated = scorer.evaluated_tokens
    warm = scorer.score(prefix, cont)
    assert scorer.evaluated_tokens - evaluated == len(scorer.tokenize(cont)) - 1  # prefix reused
    other = scorer.score(prefix, "open_drawer(drawer_top)")
    scorer.reset()
    fresh = scorer.score(prefix, "open_drawer(drawer_top)")
    p_ids = scorer._prefix_tokens(prefix)
    c_ids = scorer.tokenize(cont)
    with torch.inference_mode():
        logits = scorer.model(input_ids=torch.tensor([p_ids + c_ids])).logits[0]
    logp = torch.log_softmax(logits.float(), -1)
    ref = [float(logp[len(p_ids) - 1 + i, t]) for i, t in enumerate(c_ids)]
    assert cold.logprobs == pytest.approx(ref, abs=1e-4)
    assert warm.logprobs == pytest.approx(cold.logprobs, abs=1e-5)
    assert other.logprobs == pytest.approx(fresh.logprobs, abs=1e-5)
    assert "".join(cold.tokens) == cont and 0 < cold.csc <= 1


def test_hf_scorer_refuses_clearly(tmp_path: Path) -> None:
    pytest.importorskip("transformers")
    from nesyro.llm.hf_scorer import HFScorer, HFUnavailable

    with pytest.raises(HFUnavailable, match=r"nesyro\[hf\]") as info:
        HFScorer(str(tmp_path / "nothing-here"), local_files_only=True)
    assert "\n" not in str(info.value)

"""LLM costs per episode by role (NeSyRo vs CaP on the same episodes) and CSC scoring
throughput per backend, on the embedded Gemma 3 270M.

Why: the paper's claim is reliability at a bounded cost; this measures the cost side with a
real model behind a real OpenAI-compatible endpoint (:mod:`nesyro.llm.local`, started
here on a loopback port and stopped by PID): LLM calls and prompt/completion tokens per episode
for each role (writer, writer retries, CSC scoring, CSC feedback), and how fast each CSC
backend scores a skill against the pipeline's CSC prompt (in-process llama.cpp, the same model
over HTTP, transformers when installed).

CSC feedback is not wired into the pipeline yet; its row is what wiring would cost: one
feedback call per failed validation of the episode, replayed after the run.

Run: python benchmarks/bench_llm.py [--episodes tabletop:interaction-one:high:0,...]
     [--max-tokens 160] [--threads 1] [--skip-episodes] [--skip-scoring] [--json out.json]
Needs the csc and openai extras (transformers + torch optional). The load average is printed:
other processes on the cores skew every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from typing import Any

from rich.console import Console
from rich.table import Table

from nesyro.agent.build import make_agent
from nesyro.agent.csc import CommonSenseConfidence
from nesyro.agent.demos import DemoRetriever
from nesyro.agent.pipeline import NeSyRoConfig
from nesyro.envs.registry import make
from nesyro.llm.chat import UsageLog
from nesyro.llm.feedback import LLMFeedback, feedback_context
from nesyro.llm.llm_writer import OpenAIWriter
from nesyro.llm.local.launch import LocalServer
from nesyro.llm.openai_backend import OpenAIChat
from nesyro.llm.openai_scorer import OpenAIScorer
from nesyro.llm.scoring import Scorer, ScorerUnavailable
from nesyro.symbolic.belief import History
from nesyro.symbolic.calls import SkillCall
from nesyro.symbolic.planner import FastDownward
from nesyro.symbolic.render import object_list, view

DEFAULT_EPISODES = "tabletop:interaction-one:high:0,tabletop:auxiliary-drawer:high:0"
out = Console(width=150)


# -- episodes ------------------------------------------------------------------------------
def run_episode(
    method: str, episode: str, srv: LocalServer, fd: FastDownward, args: argparse.Namespace
) -> dict[str, Any]:
    env_name, task, level, seed = episode.split(":")
    usage = UsageLog()
    chat = OpenAIChat(srv.model_name, base_url=srv.base_url, timeout_s=300, usage=usage)
    writer = OpenAIWriter(srv.model_name, llm=chat, max_tokens=args.max_tokens, max_spec_retries=1)
    scorer = OpenAIScorer(
        srv.model_name, base_url=srv.base_url, timeout_s=300, logprobs_from_hint=True
    )
    csc = (
        CommonSenseConfidence(scorer, DemoRetriever.for_env(env_name))
        if method == "nesyro"
        else None
    )
    agent = make_agent(
        method,
        writer=writer,
        planner=fd,
        csc=csc,
        config=NeSyRoConfig(max_verify_rounds=args.max_verify_rounds),
    )
    t0 = time.perf_counter()
    trace = agent.run(make(env_name), task, level, int(seed))
    wall = time.perf_counter() - t0
    # What wiring F_csc would cost: one feedback call per failed validation.
    if method == "nesyro" and trace.root is not None:
        env = make(env_name)
        obs, instruction, _ = env.reset(int(seed), {"task": task, "level": level})
        belief = History().add(obs).belief()
        fb = LLMFeedback(chat, max_tokens=args.feedback_tokens)
        for node in trace.root.walk():
            for v in node.validations:
                if v.passed:
                    continue
                name, _, rest = v.call.partition("(")
                call = SkillCall(name, tuple(a.strip() for a in rest.rstrip(")").split(",") if a))
                ctx = feedback_context(
                    env.domain,
                    env.objects,
                    belief,
                    call,
                    instruction=instruction,
                    observation=view(env.domain, env.objects, belief).text(),
                    object_list=object_list(env.objects),
                    demonstrations="(none)",
                    nesyconf=v.nesyconf,
                    threshold=v.epsilon,
                    csc=v.csc,
                    lc=v.lc,
                )
                fb.feedback(ctx)
    roles = {k: vars(u) | {"tokens": u.tokens} for k, u in usage.by_role().items()}
    if scorer.calls:
        roles["csc_scoring"] = {
            "calls": scorer.calls,
            "prompt_tokens": scorer.prompt_tokens,
            "completion_tokens": 0,
            "seconds": scorer.seconds,
            "tokens": scorer.prompt_tokens,
        }
    return {
        "method": method,
        "episode": episode,
        "status": trace.status,
        "root": trace.root.status if trace.root else None,
        "success": trace.success,
        "irreversible": trace.irreversible_actions,
        "trace_llm_calls": trace.costs.llm_calls,
        "trace_prompt_tokens": trace.costs.prompt_tokens,
        "trace_completion_tokens": trace.costs.completion_tokens,
        "csc_calls": trace.costs.csc_calls,
        "wall_s": wall,
        "roles": roles,
    }


def episodes_table(rows: list[dict[str, Any]]) -> None:
    t = Table(title="LLM cost per episode by role (local server, Gemma 3 270M)")
    for col in ("method", "episode", "outcome", "role", "calls", "prompt tok", "compl tok", "s"):
        t.add_column(
            col, justify="right" if col in ("calls", "prompt tok", "compl tok", "s") else "left"
        )
    for r in rows:
        outcome = f"{r['root']}{' ✓' if r['success'] else ''}"
        first = True
        for role, u in sorted(r["roles"].items()):
            t.add_row(
                r["method"] if first else "",
                r["episode"] if first else "",
                outcome if first else "",
                role,
                str(u["calls"]),
                str(u["prompt_tokens"]),
                str(u["completion_tokens"]),
                f"{u['seconds']:.1f}",
            )
            first = False
        t.add_row("", "", "", "[b]episode wall[/]", "", "", "", f"{r['wall_s']:.1f}")
    out.print(t)


# -- scoring throughput --------------------------------------------------------------------
def csc_workload() -> tuple[list[str], list[str]]:
    """Two CSC prefixes as the pipeline builds them, and the skills of the episode's plan."""
    env = make("tabletop")
    obs, instruction, _ = env.reset(0, {"task": "interaction-one", "level": "high"})
    belief = History().add(obs).belief()
    csc = CommonSenseConfidence(None, DemoRetriever.for_env("tabletop"))  # type: ignore[arg-type]
    calls = [
        SkillCall("check_lock", ("drawer_top",)),
        SkillCall("open_drawer", ("drawer_top",)),
        SkillCall("open_drawer", ("drawer_bottom",)),
        SkillCall("pick", ("die_1", "table")),
        SkillCall("put_in", ("die_1", "drawer_top")),
        SkillCall("throw_away", ("battery", "bin")),
    ]
    demos = csc.demonstrations(env.domain, env.objects, belief, calls)
    observation = view(env.domain, env.objects, belief).text()
    objects = ", ".join(sorted(o.name for o in env.objects))
    prefixes = [
        csc.prefix(instruction, demos, observation, objects),
        csc.prefix("Put a die into the top drawer", demos, observation, objects),
    ]
    return prefixes, [c.to_code() for c in calls]


def measure(name: str, scorer: Scorer, repeats: int) -> dict[str, Any]:
    """Cold: a prefix no cache has seen (a unique first line defeats KV reuse in-process and
    in the server alike); warm: the other skills against the same prefix."""
    prefixes, skills = csc_workload()
    cold, warm = [], []
    for r in range(repeats):
        for k, base in enumerate(prefixes):
            prefix = f"# run {r}.{k} of {name}\n{base}"
            t0 = time.perf_counter()
            scorer.score(prefix, skills[0])
            cold.append(time.perf_counter() - t0)
            for s in skills[1:]:
                t0 = time.perf_counter()
                scorer.score(prefix, s)
                warm.append(time.perf_counter() - t0)
    med = statistics.median(warm)
    return {
        "backend": name,
        "cold_s": statistics.median(cold),
        "warm_s": med,
        "skills_per_s": 1.0 / med if med > 0 else float("inf"),
        "n": len(cold) + len(warm),
    }


def scoring(args: argparse.Namespace, srv: LocalServer | None) -> list[dict[str, Any]]:
    rows = []
    from nesyro.llm.llamacpp_scorer import LlamaCppScorer

    with LlamaCppScorer(n_ctx=4096, n_threads=args.threads) as s:
        rows.append(measure(f"llama.cpp in-process ({args.threads} thread)", s, args.repeats))
    if srv is not None:
        http = OpenAIScorer(
            srv.model_name, base_url=srv.base_url, timeout_s=600, logprobs_from_hint=True
        )
        rows.append(measure("HTTP local server (echo, offset hint)", http, args.repeats))
        full = OpenAIScorer(srv.model_name, base_url=srv.base_url, timeout_s=600, mode="echo")
        prefixes, skills = csc_workload()
        t0 = time.perf_counter()
        full.score("# full echo\n" + prefixes[0], skills[0])  # a prefix the server has not seen
        rows.append(
            {
                "backend": "HTTP local server (full echo, no hint)",
                "cold_s": time.perf_counter() - t0,
                "warm_s": float("nan"),
                "skills_per_s": float("nan"),
                "n": 1,
            }
        )
    try:
        from nesyro.llm.hf_scorer import HFScorer

        model_dir = args.hf_model
        if model_dir:
            hf = HFScorer(
                model_dir, gguf_file=args.hf_gguf, local_files_only=True, threads=args.threads
            )
            rows.append(measure(f"transformers ({model_dir})", hf, args.repeats))
    except ScorerUnavailable as e:
        out.print(f"[yellow]transformers scorer skipped:[/] {e}")
    return rows


def scoring_table(rows: list[dict[str, Any]]) -> None:
    t = Table(title="CSC scoring on the pipeline's CSC prompt (median)")
    for col in ("backend", "cold s (new prefix)", "warm s / skill", "skills/s", "n"):
        t.add_column(col, justify="left" if col == "backend" else "right")
    for r in rows:
        t.add_row(
            r["backend"],
            f"{r['cold_s']:.2f}",
            f"{r['warm_s']:.3f}",
            f"{r['skills_per_s']:.1f}",
            str(r["n"]),
        )
    out.print(t)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", default=DEFAULT_EPISODES)
    p.add_argument("--methods", default="nesyro,cap")
    p.add_argument("--max-tokens", type=int, default=160)
    p.add_argument("--feedback-tokens", type=int, default=96)
    p.add_argument("--max-verify-rounds", type=int, default=2)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--hf-model", default=None, help="folder of a transformers model to time")
    p.add_argument("--hf-gguf", default=None, help="GGUF file inside --hf-model")
    p.add_argument("--skip-episodes", action="store_true")
    p.add_argument("--skip-scoring", action="store_true")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    out.print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    report: dict[str, Any] = {"episodes": [], "scoring": []}
    try:
        srv = LocalServer(threads=args.threads, n_ctx=4096, max_tokens_cap=1024).start()
    except RuntimeError as e:
        print(f"cannot start the local server: {e}", file=sys.stderr)
        return 2
    try:
        if not args.skip_episodes:
            fd = FastDownward(timeout_s=60.0)
            for episode in args.episodes.split(","):
                for method in args.methods.split(","):
                    row = run_episode(method, episode, srv, fd, args)
                    report["episodes"].append(row)
                    out.print(
                        f"{method} {episode}: {row['root']} in {row['wall_s']:.1f} s, "
                        f"{row['trace_llm_calls']} writer calls"
                    )
            episodes_table(report["episodes"])
        if not args.skip_scoring:
            report["scoring"] = scoring(args, srv)
            scoring_table(report["scoring"])
    finally:
        srv.stop()
    out.print(f"load average after: {os.getloadavg()[0]:.2f}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=2, default=str)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

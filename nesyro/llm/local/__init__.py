"""The embedded model behind an OpenAI-compatible HTTP endpoint, on this machine.

Why this exists: ``python -m llama_cpp.server`` (llama-cpp-python 0.3.36) dies with SIGSEGV on
its first decode on VMs that advertise Intel AMX without really enabling it, and neither the
server nor ``llama_cpp.Llama`` exposes ``use_extra_bufts`` or an environment variable to turn the
AMX / repacking buffer types off (ggml-cpu reads none; see ``docs/llm.md``). With the switch
patched in, the stock server runs, but its echo + logprobs path sorts the 262k-entry vocabulary
in Python for every prompt token (70 s for a 185-token prompt here) and keeps n_ctx x 262k
logits (2 GiB at n_ctx 2048). So nesyro serves the model itself, loaded exactly as the CSC
scorer loads it (:class:`~nesyro.llm.llamacpp_scorer.LlamaCppScorer`, extra buffer types off).

Three modules, one job each:

* :mod:`nesyro.llm.local.engine` — the in-process model: chat markup, greedy generation and
  prompt log-probabilities (:class:`~nesyro.llm.local.engine.LlamaEngine`);
* :mod:`nesyro.llm.local.server` — the OpenAI-compatible HTTP server over an engine
  (``python -m nesyro.llm.local``);
* :mod:`nesyro.llm.local.launch` — :class:`~nesyro.llm.local.launch.LocalServer`, which starts
  that server in a child process on a free loopback port and stops it by PID.
"""

"""CSC scorer on a Hugging Face transformers causal LM (optional extra ``hf``).

For models that have no GGUF, or to check the llama.cpp scorer against a reference
implementation. Same contract as :class:`~nesyro.llm.llamacpp_scorer.LlamaCppScorer`: prefix
and continuation are tokenised separately (BOS once, in front of the prefix, if the tokenizer
adds one), only the continuation's tokens are scored, and the prefix's KV cache is reused when
consecutive calls share it (cropped back after each call; models whose cache cannot be cropped
simply recompute). ``torch`` and ``transformers`` are imported lazily, so a missing extra is a
:class:`~nesyro.llm.scoring.ScorerUnavailable` that names the right install command.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

from nesyro.llm.scoring import ScorerUnavailable, TokenScores

__all__ = ["HF_INSTALL_HINT", "HFScorer", "HFUnavailable"]

HF_INSTALL_HINT = 'pip install "nesyro[hf]"'


class HFUnavailable(ScorerUnavailable):
    def __init__(self, reason: str) -> None:
        RuntimeError.__init__(self, f"{reason}; install the hf extra with: {HF_INSTALL_HINT}")
        self.reason = reason


def _import() -> tuple[Any, Any]:
    try:
        import torch
        import transformers
    except ImportError as e:
        raise HFUnavailable(f"torch and transformers are needed for hf: scorers ({e})") from e
    return torch, transformers


class HFScorer:
    """Score continuations with ``AutoModelForCausalLM`` on CPU (or ``device``)."""

    def __init__(
        self,
        name_or_path: str,
        *,
        device: str = "cpu",
        dtype: str | None = None,
        revision: str | None = None,
        local_files_only: bool = False,
        gguf_file: str | None = None,
        threads: int | None = None,
        model: Any = None,
        tokenizer: Any = None,
    ) -> None:
        """Load a model by hub name or local folder (``gguf_file``: a GGUF inside it, which
        transformers dequantises; needs the ``gguf`` package). ``model``/``tokenizer`` may be
        given ready-made instead."""
        torch, transformers = _import()
        self._torch = torch
        if threads:
            torch.set_num_threads(threads)
        self.name = f"hf:{name_or_path}"
        options: dict[str, Any] = {"local_files_only": local_files_only}
        if revision:
            options["revision"] = revision
        if gguf_file:
            options["gguf_file"] = gguf_file
        try:
            self.tokenizer = tokenizer or transformers.AutoTokenizer.from_pretrained(
                name_or_path, **options
            )
            if model is None:
                model_options = dict(options)
                if dtype:
                    model_options["dtype"] = getattr(torch, dtype)
                model = transformers.AutoModelForCausalLM.from_pretrained(
                    name_or_path, **model_options
                )
        except (OSError, ValueError, ImportError) as e:
            where = Path(name_or_path)
            what = "folder" if where.exists() else "model"
            raise HFUnavailable(
                f"transformers could not load the {what} {name_or_path!r}: "
                + " ".join(str(e).split())[:300]
            ) from None
        self.model = model.to(device).eval()
        self.device = device
        # transformers 5 renamed ``past_key_values`` to ``cache`` (input and output)
        import inspect

        params = inspect.signature(self.model.forward).parameters
        self._cache_arg = "cache" if "cache" in params else "past_key_values"
        self._lock = threading.Lock()
        self._prefix_ids: list[int] | None = None
        self._past: Any = None
        self._prefix_logits: Any = None
        self._reuse = True
        self.evaluated_tokens = 0

    # -- tokens ----------------------------------------------------------------------------
    def _prefix_tokens(self, prefix: str) -> list[int]:
        tok = self.tokenizer
        ids = list(tok(prefix, add_special_tokens=True)["input_ids"])
        bos, eos = tok.bos_token_id, tok.eos_token_id
        if eos is not None and eos != bos and ids and ids[-1] == eos:
            ids = ids[:-1]  # tokenizers that close every text with EOS
        if bos is not None and ids[:2] == [bos, bos]:
            ids = ids[1:]
        if not ids:
            if bos is None:
                raise ValueError("prefix is empty and the tokenizer has no BOS token")
            ids = [bos]
        return ids

    def tokenize(self, text: str) -> list[int]:
        return list(self.tokenizer(text, add_special_tokens=False)["input_ids"])

    # -- scoring ---------------------------------------------------------------------------
    def score(self, prefix: str, continuation: str) -> TokenScores:
        p_ids = self._prefix_tokens(prefix)
        c_ids = self.tokenize(continuation)
        if not c_ids:
            raise ValueError("continuation is empty: there is nothing to score")
        limit = getattr(self.model.config, "max_position_embeddings", None)
        if limit and len(p_ids) + len(c_ids) > limit:
            raise ValueError(
                f"prefix ({len(p_ids)} tokens) + continuation ({len(c_ids)} tokens) exceed "
                f"the model's {limit} positions"
            )
        torch = self._torch
        with self._lock, torch.inference_mode():
            rows = self._rows(p_ids, c_ids)
            logp = torch.log_softmax(rows.float(), dim=-1)
            target = torch.tensor(c_ids, device=logp.device)[:, None]
            values = logp.gather(1, target)[:, 0].tolist()
        pieces = tuple(self.tokenizer.decode([t]) for t in c_ids)
        return TokenScores(pieces, tuple(min(0.0, float(v)) for v in values))

    def _forward(self, ids: list[int], past: Any = None) -> Any:
        torch = self._torch
        x = torch.tensor([ids], device=self.device)
        self.evaluated_tokens += len(ids)
        return self.model(input_ids=x, use_cache=True, **{self._cache_arg: past})

    def _cache_of(self, out: Any) -> Any:
        return out.get(self._cache_arg) if hasattr(out, "get") else None

    def _rows(self, p_ids: list[int], c_ids: list[int]) -> Any:
        """Next-token logits for the last prefix token and every continuation token but the
        last, as a (len(c_ids), vocab) tensor."""
        torch = self._torch
        if self._reuse and self._past is not None and p_ids == self._prefix_ids:
            first = self._prefix_logits
        else:
            self._past = None
            out = self._forward(p_ids)
            first = out.logits[0, -1]
            self._prefix_ids, self._prefix_logits = list(p_ids), first
            self._past = self._cache_of(out) if self._reuse else None
        if len(c_ids) == 1:
            return first[None, :]
        past = self._past
        if past is not None:
            try:
                out = self._forward(c_ids[:-1], past)
                past.crop(-(len(c_ids) - 1))  # back to the prefix (negative: tokens to drop)
                if past.get_seq_length() != len(p_ids):
                    raise ValueError("the cache did not crop back to the prefix")
                return torch.cat([first[None, :], out.logits[0]], dim=0)
            except (AttributeError, RuntimeError, TypeError, ValueError, NotImplementedError):
                self._reuse, self._past = False, None  # this cache cannot be cropped
        out = self._forward(p_ids + c_ids[:-1])
        return out.logits[0, len(p_ids) - 1 :]

    def reset(self) -> None:
        with self._lock:
            self._prefix_ids, self._past, self._prefix_logits = None, None, None

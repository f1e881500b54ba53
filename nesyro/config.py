"""Run settings from a TOML file, merged with command-line flags (flags win).

```toml
[llm]
writer = "openai-compatible"          # offline | openai:MODEL | openai-compatible[:MODEL]
base_url = "http://127.0.0.1:8080/v1"
model = "gemma-3-270m"
max_tokens = 512
record = "runs/cassette.sqlite"       # or: replay = "runs/cassette.sqlite"
feedback = "llm"                      # CSC feedback: offline (symbolic) | llm
probe_goal = "symbolic"               # MakeProbeGoal: symbolic | llm

[csc]
model = "embedded"                    # embedded | llamacpp:/path.gguf | hf:NAME | openai-compatible

[run]
epsilon = 0.2                         # default: the environment's calibrated threshold
lc = "strict"                         # paper | strict | probabilistic
csc_rule = "risk"                     # risk | paper
faults = "llm"                        # the offline writer's mistakes: none | mild | llm | 0.3
max_tokens_per_episode = 20000
max_llm_calls = 30
max_llm_seconds = 600                 # wall time an episode may wait on LLMs
```

The file is an I/O edge, so it is read into frozen pydantic models that refuse unknown keys,
and every problem comes back as one line naming the file and the key (``ConfigError``), e.g.
``nesyro.toml: llm.timeout_s: Input should be greater than 0 (got -1)``.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

__all__ = [
    "CLI_FLAGS",
    "CSCSettings",
    "ConfigError",
    "LLMSettings",
    "RunSettings",
    "Settings",
    "load_config",
    "merge",
    "resolve",
]

WRITER_SPEC = re.compile(r"^(offline|openai:[^\s]+|openai-compatible(:[^\s]+)?)$")
SCORER_SPEC = re.compile(r"^(embedded|llamacpp:.+|hf:.+|openai-compatible(:[^\s]+)?|none)$")


class ConfigError(ValueError):
    """A setting that cannot be used; one line naming where it came from."""


class _Section(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class LLMSettings(_Section):
    writer: str = Field("offline", description="offline | openai:MODEL | openai-compatible")
    base_url: str | None = Field(None, description="OpenAI-compatible endpoint, .../v1")
    model: str | None = Field(None, description="model name the endpoint serves")
    api_key_env: str | None = Field(None, description="environment variable holding the key")
    timeout_s: float = Field(60.0, gt=0)
    max_retries: int = Field(4, ge=0, le=20)
    max_tokens: int = Field(1024, ge=1, le=65536)
    temperature: float | None = Field(0.0, ge=0, le=2)
    max_spec_retries: int = Field(2, ge=0, le=10)
    cot: bool = False
    record: str | None = None
    replay: str | None = None
    feedback: Literal["offline", "llm"] = "offline"
    probe_goal: Literal["symbolic", "llm"] = "symbolic"

    @field_validator("writer")
    @classmethod
    def _writer(cls, v: str) -> str:
        if not WRITER_SPEC.match(v):
            raise ValueError(
                f"unknown writer {v!r}; use offline, openai:MODEL or openai-compatible"
            )
        return v


class CSCSettings(_Section):
    model: str = Field(
        "embedded", description="embedded | llamacpp:PATH | hf:NAME | openai-compatible | none"
    )
    base_url: str | None = Field(None, description="scoring endpoint (default: llm.base_url)")
    server_model: str | None = Field(None, description="model name there (default: llm.model)")
    mode: Literal["auto", "echo", "prompt_logprobs"] = "auto"
    logprobs_from_hint: bool = False

    @field_validator("model")
    @classmethod
    def _model(cls, v: str) -> str:
        if not SCORER_SPEC.match(v):
            raise ValueError(
                f"unknown CSC scorer {v!r}; use embedded, llamacpp:PATH, hf:NAME, "
                "openai-compatible or none"
            )
        return v


class RunSettings(_Section):
    """How NeSyRo decides: ε, LC mode, CSC rule and α are resolved here, once, for the CLI,
    the Python API and the benchmark alike (their checks are the agent layer's own)."""

    epsilon: float | None = Field(None, ge=0, le=1)
    lc: str = Field("strict", description="LC mode: paper | strict | probabilistic")
    csc_rule: str = Field("risk", description="how CSC decides: risk | paper")
    alpha: float | None = Field(None, description="the risk rule's α (None: calibrated)")
    faults: str = Field("llm", description="the offline writer's mistakes: a profile or rate")
    max_tokens_per_episode: int | None = Field(None, ge=1)
    max_llm_calls: int | None = Field(None, ge=1)
    max_llm_seconds: float | None = Field(None, gt=0)
    max_verify_rounds: int | None = Field(None, ge=1, le=20)
    max_depth: int | None = Field(None, ge=0, le=10)
    max_probes: int | None = Field(None, ge=0, le=100)

    @field_validator("lc")
    @classmethod
    def _lc(cls, v: str) -> str:
        from nesyro.agent.validation import check_lc

        return check_lc(v)

    @field_validator("csc_rule")
    @classmethod
    def _csc_rule(cls, v: str) -> str:
        from nesyro.agent.calibrate import check_csc_rule

        return check_csc_rule(v)

    @field_validator("alpha")
    @classmethod
    def _alpha(cls, v: float | None) -> float | None:
        from nesyro.agent.calibrate import check_alpha

        return check_alpha(v)

    @field_validator("faults", mode="before")
    @classmethod
    def _faults(cls, v: Any) -> str:
        from nesyro.offline.profiles import FaultProfile, parse_faults

        parsed = parse_faults(v)  # a bad profile name or rate: its one-line error
        if isinstance(parsed, FaultProfile) and not isinstance(v, str):
            return parsed.name  # a profile object given in Python: its name
        return str(v)


class Settings(_Section):
    llm: LLMSettings = LLMSettings()
    csc: CSCSettings = CSCSettings()
    run: RunSettings = RunSettings()

    @model_validator(mode="after")
    def _consistent(self) -> Settings:
        llm = self.llm
        if llm.record and llm.replay:
            raise ValueError("llm.record and llm.replay exclude each other: choose one")
        if llm.writer.startswith("openai-compatible"):
            model = llm.writer.partition(":")[2] or llm.model
            if not model:
                raise ValueError("llm.model is required for the openai-compatible writer")
            if not llm.base_url and not llm.replay:
                raise ValueError(
                    "llm.base_url is required for the openai-compatible writer (or llm.replay)"
                )
        if self.csc.model.startswith("openai-compatible"):
            if not (self.csc.base_url or llm.base_url or llm.replay):
                raise ValueError("csc.base_url (or llm.base_url) is required to score over HTTP")
            if not (self.csc.model.partition(":")[2] or self.csc.server_model or llm.model):
                raise ValueError("csc.server_model (or llm.model) is required to score over HTTP")
        return self

    # -- derived ---------------------------------------------------------------------------
    @property
    def writer_model(self) -> str | None:
        spec = self.llm.writer
        if spec.startswith("openai:") or spec.startswith("openai-compatible:"):
            return spec.partition(":")[2]
        return self.llm.model

    @property
    def scorer_model(self) -> str | None:
        return (
            self.csc.model.partition(":")[2]
            if self.csc.model.startswith("openai-compatible:")
            else (self.csc.server_model or self.llm.model)
        )


#: CLI option -> setting path; ``merge`` takes these names as keyword arguments.
CLI_FLAGS: dict[str, str] = {
    "llm": "llm.writer",
    "base_url": "llm.base_url",
    "model": "llm.model",
    "api_key_env": "llm.api_key_env",
    "timeout": "llm.timeout_s",
    "max_tokens": "llm.max_tokens",
    "temperature": "llm.temperature",
    "record": "llm.record",
    "replay": "llm.replay",
    "feedback": "llm.feedback",
    "probe_goal": "llm.probe_goal",
    "cot": "llm.cot",
    "csc": "csc.model",
    "csc_base_url": "csc.base_url",
    "csc_model": "csc.server_model",
    "epsilon": "run.epsilon",
    "max_tokens_per_episode": "run.max_tokens_per_episode",
    "max_llm_calls": "run.max_llm_calls",
    "max_llm_seconds": "run.max_llm_seconds",
    "max_verify_rounds": "run.max_verify_rounds",
    "max_depth": "run.max_depth",
    "max_probes": "run.max_probes",
    "lc": "run.lc",
    "csc_rule": "run.csc_rule",
    "alpha": "run.alpha",
    "faults": "run.faults",
}


def _loc(loc: tuple[int | str, ...]) -> str:
    return ".".join(str(p) for p in loc) or "config"


def _describe(
    e: ValidationError, source: str, flags: Mapping[str, str] | None = None
) -> ConfigError:
    """One line; a setting a flag gave is named by its flag (``--alpha``), not its path."""
    flags = flags or {}
    parts = []
    for err in e.errors(include_url=False)[:3]:
        msg = str(err["msg"]).removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown setting"
        elif err["type"] not in ("value_error", "missing") and "input" in err:
            msg += f" (got {err['input']!r})"
        where = _loc(tuple(err["loc"]))
        if where in flags:  # given on the command line: its flag, and the setting it sets
            where = f"{flags[where]} ({where})"
        parts.append(msg if where == "config" else f"{where}: {msg}")
    return ConfigError(f"{source}: " + "; ".join(parts))


def _validate(
    data: Mapping[str, Any], source: str, flags: Mapping[str, str] | None = None
) -> Settings:
    try:
        return Settings.model_validate(dict(data))
    except ValidationError as e:
        raise _describe(e, source, flags) from None


def load_config(path: str | Path) -> Settings:
    """Read and validate a TOML config file."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: config file not found") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: invalid TOML: {e}") from None
    except OSError as e:
        raise ConfigError(f"{p}: cannot read: {e.strerror}") from None
    return _validate(data, str(p))


def merge(settings: Settings, **flags: Any) -> Settings:
    """``settings`` with every CLI flag that was given (not None) put over it."""
    unknown = sorted(set(flags) - set(CLI_FLAGS))
    if unknown:
        raise ConfigError(f"unknown flag(s) {', '.join(unknown)}")
    if flags.get("record") and flags.get("replay"):
        raise ConfigError("command line: --record and --replay exclude each other: choose one")
    data = settings.model_dump()
    given: dict[str, str] = {}  # setting path -> the flag that gave it
    for name, value in flags.items():
        if value is None:
            continue
        section, key = CLI_FLAGS[name].split(".")
        data[section][key] = value
        given[CLI_FLAGS[name]] = "--" + name.replace("_", "-")
        if name == "record":
            data["llm"]["replay"] = None
        elif name == "replay":
            data["llm"]["record"] = None
    return _validate(data, "command line" if given else "config", given)


def resolve(config: str | Path | None = None, **flags: Any) -> Settings:
    """The settings of a run: the file (if any), then the flags."""
    base = load_config(config) if config is not None else Settings()
    return merge(base, **flags)

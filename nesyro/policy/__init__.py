"""Policy code: static parsing into skill calls and sandboxed execution."""

from nesyro.policy.parse import (
    ParsedPolicy,
    PolicyError,
    SkillCall,
    calls_to_code,
    extract_code,
    freeze_prefix,
    parse_policy,
    splice,
)
from nesyro.policy.sandbox import SandboxResult, SandboxViolation, check_ast, run_policy

__all__ = [
    "ParsedPolicy",
    "PolicyError",
    "SandboxResult",
    "SandboxViolation",
    "SkillCall",
    "calls_to_code",
    "check_ast",
    "extract_code",
    "freeze_prefix",
    "parse_policy",
    "run_policy",
    "splice",
]

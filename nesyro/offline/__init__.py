"""The offline writer: an LLM stand-in that calls no model (grammar, writer, mistakes)."""

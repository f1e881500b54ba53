"""``python -m nesyro.llm.local``: serve a GGUF model over an OpenAI-compatible API."""

import os

from nesyro.llm.local.server import main

if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()

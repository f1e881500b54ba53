"""The local server's entry point and launcher without a model: ``python -m nesyro.llm.local``
is wired to the server, and a server that cannot start is reported by the launcher in one line
(its exit code and stderr), with the child gone. The model-backed paths are in
``test_local_server_episode.py`` (slow)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from nesyro.llm.local.engine import render_chat
from nesyro.llm.local.launch import LocalServer


def test_the_package_runs_as_the_server() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "nesyro.llm.local", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert out.stdout.startswith("usage: python -m nesyro.llm.local")
    assert "--chat-format" in out.stdout and "--max-tokens-cap" in out.stdout


def test_a_server_that_cannot_start_is_one_clear_error(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-model.gguf"
    srv = LocalServer(str(missing), startup_timeout_s=60)
    with pytest.raises(RuntimeError) as info:
        srv.start()
    message = str(info.value)
    assert message.startswith("local server exited with code 2: error:")
    assert str(missing) in message and "\n" not in message
    assert srv.proc is None and srv.pid is None


def test_gemma_markup_folds_the_system_text_into_the_next_user_turn() -> None:
    text = render_chat(
        [
            {"role": "system", "content": "Be brief."},
            {"role": "user", "content": [{"type": "text", "text": "Hi"}]},
            {"role": "assistant", "content": "Hello"},
            {"role": "user", "content": "Bye"},
        ]
    )
    assert text == (
        "<bos><start_of_turn>user\nBe brief.\n\nHi<end_of_turn>\n"
        "<start_of_turn>model\nHello<end_of_turn>\n"
        "<start_of_turn>user\nBye<end_of_turn>\n"
        "<start_of_turn>model\n"
    )
    assert render_chat([{"role": "user", "content": "x"}], "chatml").endswith(
        "<|im_start|>assistant\n"
    )


@pytest.mark.parametrize(
    ("messages", "fmt", "error"),
    [
        ([], "gemma", "messages must not be empty"),
        ([{"role": "robot", "content": "x"}], "gemma", "each message needs a role"),
        ([{"role": "user", "content": "x"}], "llama9", "unknown chat format 'llama9'"),
    ],
)
def test_bad_chat_input_is_one_line_error(messages: list, fmt: str, error: str) -> None:
    with pytest.raises(ValueError, match=error):
        render_chat(messages, fmt)

"""``nesyro view``: a trace's policy tree, or a sweep's tables and episodes, in the browser."""

from __future__ import annotations

from typing import Annotated

import typer

from nesyro.commands.common import err, fail, out

__all__ = ["view_cmd"]


def view_cmd(
    path: Annotated[str, typer.Argument(help="a trace (JSON) or a results database (SQLite)")],
    output: Annotated[
        str | None, typer.Option("--output", "-o", help="the HTML file (default: PATH.html)")
    ] = None,
    serve: Annotated[
        bool, typer.Option("--serve", help="serve the page on 127.0.0.1 instead of writing it")
    ] = False,
    port: Annotated[int, typer.Option(help="port for --serve (0: any free port)")] = 8765,
    open_page: Annotated[
        bool, typer.Option("--open", help="open the page in the browser (needs a display)")
    ] = False,
) -> None:
    """See a run in the browser: a trace's policy tree, or a sweep's tables and episodes."""
    from nesyro.view.page import ViewError, write_page
    from nesyro.view.serve import make_server, open_in_browser

    try:
        if serve:
            server = make_server(path, port)
        else:
            page = write_page(path, output)
    except ViewError as e:
        fail(str(e))
    except OSError as e:
        fail(f"cannot serve on 127.0.0.1:{port}: {e}")
    if not serve:
        out.print(f"page written to {page}")
        if open_page and not open_in_browser(page):
            err.print("no display here: open the file in a browser")
        return
    url = f"http://127.0.0.1:{server.server_address[1]}/"
    out.print(f"serving {path} at {url} (Ctrl-C stops)")
    if open_page:
        open_in_browser(url)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()

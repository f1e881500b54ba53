"""A browser view of what a run did: one self-contained HTML page per trace or sweep.

``nesyro view TRACE.json`` renders an episode's policy tree (verification rounds with Z3's
feedback, each skill's CSC, LC and NeSyConf against ε, probes nested under the skill that
triggered them, refinements with their frozen prefix, the executed trajectory); ``nesyro view
RESULTS.sqlite`` renders a sweep browser (the paper-style tables with ours beside the paper's,
each cell's episodes, each episode's trace). The pages carry their CSS, JavaScript, data and
images inline: they open from disk with no network.
"""

from nesyro.view.page import (
    ViewError,
    load_trace,
    sweep_page,
    trace_page,
    trace_view_model,
    write_page,
)

__all__ = [
    "ViewError",
    "load_trace",
    "sweep_page",
    "trace_page",
    "trace_view_model",
    "write_page",
]

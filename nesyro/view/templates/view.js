/* nesyro view: draws a trace or a sweep from the JSON view model the page carries.
   No dependencies, no network: everything the page shows is in the page. */
(function () {
  "use strict";

  function h(tag, attrs) {
    var el = document.createElement(tag);
    if (attrs) {
      for (var k in attrs) {
        if (!Object.prototype.hasOwnProperty.call(attrs, k)) continue;
        var v = attrs[k];
        if (v === null || v === undefined || v === false) continue;
        if (k === "text") el.textContent = v;
        else if (k === "class") el.className = v;
        else if (k.slice(0, 2) === "on") el.addEventListener(k.slice(2), v);
        else el.setAttribute(k, v === true ? "" : v);
      }
    }
    for (var i = 2; i < arguments.length; i++) add(el, arguments[i]);
    return el;
  }
  function add(el, child) {
    if (child === null || child === undefined || child === false) return;
    if (Array.isArray(child)) { child.forEach(function (c) { add(el, c); }); return; }
    el.appendChild(typeof child === "string" || typeof child === "number"
      ? document.createTextNode(String(child)) : child);
  }
  function fmt(v, digits) {
    if (v === null || v === undefined) return "—";
    if (typeof v === "number") return Number.isInteger(v) ? String(v) : v.toFixed(digits || 3);
    return String(v);
  }
  function lcText(s) {
    if (s.lc === null || s.lc === undefined) return "?";
    return fmt(s.lc);
  }
  function section(id, title, open, body, extraClass) {
    return h("details", { id: id, class: "panel " + (extraClass || ""), open: open },
      h("summary", { class: "nav" }, h("span", { class: "title", text: title })), body);
  }
  function badge(text, kind) { return h("span", { class: "badge " + (kind || ""), text: text }); }

  // -- trace -------------------------------------------------------------------------------
  function header(vm) {
    var d = vm.header;
    var fields = [
      ["task", d.task ? d.task + (d.task_type ? " (" + d.task_type + ")" : "") :
        "none (a free-text instruction, not judged)"],
      ["instruction", d.instruction],
      ["level", d.level], ["seed", d.seed], ["method", d.method], ["env", d.env],
      ["writer", d.writer], ["CSC model", d.csc_model || "none"],
      ["ε", fmt(d.epsilon, 4)], ["CSC rule", d.csc_rule || "none"],
      ["LC mode", d.lc_mode || "none"],
    ];
    if (d.noise) fields.push(["noise", d.noise]);
    var outcome = [
      ["result", d.status === "error" ? "error" : d.success === null ? "not judged" :
        (d.success ? "success" : "failure")],
      ["GC", fmt(d.gc, 2)], ["IA", fmt(d.irreversible_actions) +
        (d.irreversible_undocumented ? " (" + d.irreversible_undocumented + " undocumented)" : "")],
      ["probe steps", fmt(d.probes_executed)], ["wall s", fmt(d.wall_seconds, 2)],
    ];
    var c = vm.costs || {};
    var costs = ["llm_calls", "csc_calls", "planner_calls", "z3_checks"].map(function (k) {
      return k.replace("_", " ") + " " + fmt(c[k]);
    }).join(" · ");
    function dl(items) {
      return h("dl", { class: "fields" }, items.map(function (f) {
        var key = f[0].toLowerCase().replace(/[^a-zε]+/g, "_");
        return h("div", { class: "field", "data-field": key }, h("dt", { text: f[0] }),
          h("dd", { text: fmt(f[1]) }));
      }));
    }
    var state = d.status === "error" ? "bad" : d.success ? "good" : "warn";
    return h("header", { id: "episode-header", class: "episode " + state },
      h("h1", null, h("span", { text: d.instruction || d.task }), " ",
        badge(outcome[0][1], state)),
      dl(fields), dl(outcome), h("p", { class: "costs", text: costs }),
      d.status === "error" ? h("p", { class: "error", id: "episode-error", role: "alert",
        text: "error: " + d.error }) : null);
  }

  function scoreBar(name, metric, value, shown, eps) {
    var pct = value === null || value === undefined ? 0 : Math.max(0, Math.min(1, value)) * 100;
    var below = value !== null && value !== undefined && eps !== null && eps !== undefined &&
      value < eps;
    return h("div", { class: "score " + (below ? "below" : "above") + (value === null ||
      value === undefined ? " none" : ""), "data-metric": metric, "data-value": value === null ||
      value === undefined ? "" : value, title: name + " " + shown + (eps !== null &&
      eps !== undefined ? " (ε " + fmt(eps, 4) + ")" : "") },
      h("span", { class: "label", text: name }),
      h("span", { class: "bar" }, h("span", { class: "fill", style: "width:" + pct + "%" }),
        eps !== null && eps !== undefined ? h("span", { class: "eps", style: "left:" +
          Math.min(100, eps * 100) + "%" }) : null),
      h("span", { class: "value", text: shown }));
  }

  function skill(s) {
    var decided = s.decided_by ? badge("decided by " + s.decided_by.toUpperCase(),
      "decided " + s.decided_by) : null;
    var li = h("li", { class: "skill " + (s.passed ? "passed" : "failed"), "data-index": s.index,
      "data-call": s.call, "data-csc": s.csc === null ? "" : s.csc, "data-lc": s.lc === null ? ""
        : s.lc, "data-nesyconf": s.nesyconf, "data-passed": s.passed ? "true" : "false",
      "data-decided-by": s.decided_by || "" },
      h("div", { class: "skill-head" },
        h("code", { class: "call", text: "f" + s.index + " " + s.call }),
        badge(s.passed ? "passed" : "below " + (s.threshold_name || "ε"),
          s.passed ? "good" : "bad"),
        badge("LC: " + s.lc_status, "muted"), decided),
      h("div", { class: "scores" },
        scoreBar("CSC", "csc", s.csc, s.csc === null ? "—" : fmt(s.csc), s.epsilon),
        scoreBar("LC", "lc", s.lc, lcText(s), s.epsilon),
        scoreBar("NeSyConf", "nesyconf", s.nesyconf, fmt(s.nesyconf), s.epsilon)),
      s.feedback ? h("p", { class: "feedback", text: s.feedback }) : null);
    if (s.probes && s.probes.length) {
      li.appendChild(h("div", { class: "probes", "data-probes-for": s.index },
        s.probes.map(function (p) { return node(p); })));
    }
    return li;
  }

  function round(r, pass) {
    var code = h("pre", { class: "code" }, r.lines.map(function (l) {
      return h("span", { class: "line" + (l.core ? " core" : "") + (l.frozen ? " frozen" : ""),
        "data-line": l.n }, h("span", { class: "ln", text: String(l.n) }), l.text + "\n");
    }));
    var spec = r.spec ? h("details", { class: "spec" }, h("summary", { class: "nav",
      text: "T_spec" }), h("pre", { class: "code", text: r.spec })) : null;
    return h("div", { class: "round " + (r.ok ? "ok" : "unsat"), "data-attempt": r.attempt },
      h("div", { class: "round-head" }, h("strong", { text: "round " + (r.attempt + 1) }), " ",
        badge(r.ok ? "Z3: verified" : "Z3: violated", r.ok ? "good" : "bad"),
        r.frozen ? badge("frozen n = " + r.frozen, "muted") : null,
        badge("writer " + r.writer, "muted")),
      code, r.feedback ? h("pre", { class: "feedback z3", text: r.feedback }) : null, spec);
  }

  function passView(p) {
    var title = p.refinement_at === null || p.refinement_at === undefined
      ? "verification" : "refinement from call " + p.refinement_at;
    var frozen = p.refinement_at !== null && p.refinement_at !== undefined
      ? h("p", { class: "frozen-prefix", "data-frozen": p.frozen.length },
        "frozen prefix: ", p.frozen.length ? p.frozen.map(function (c) {
          return h("code", { text: c });
        }) : h("em", { text: "none (regenerated from the first call)" }))
      : null;
    return h("details", { class: "pass " + (p.ok ? "ok" : "unsat"), open: true,
      "data-pass": p.pass },
      h("summary", { class: "nav" }, h("span", { text: title }), " ",
        badge(p.rounds.length + " round" + (p.rounds.length === 1 ? "" : "s"), "muted"), " ",
        badge(p.ok ? "verified" : "not verified", p.ok ? "good" : "bad")),
      frozen, p.rounds.map(function (r) { return round(r, p); }));
  }

  function steps(list, cls) {
    return h("ol", { class: "steps " + (cls || "") }, list.map(function (s, i) {
      return h("li", { class: "step " + (s.success ? "ok" : "failed") + (s.probe ? " probe" : ""),
        "data-call": s.call, "data-step": i },
        h("div", { class: "step-head" }, h("code", { text: s.call }),
          s.probe ? badge("probe", "probe") : null,
          badge(s.success ? "ok" : "failed", s.success ? "good" : "bad"),
          s.hazard ? badge("irreversible: " + s.hazard, "bad") : null),
        h("p", { class: "observed", text: s.message }),
        s.still_src ? h("img", { class: "still", src: s.still_src, alt: "scene after " + s.call,
          loading: "lazy" }) : s.still ? h("p", { class: "muted", text: "still: " + s.still +
            " (not found)" }) : null);
    }));
  }

  function node(n) {
    var isMain = n.kind === "main";
    var name = isMain ? "π_main" : "π_probe";
    var good = n.status === "grounded";
    var el = h("details", { class: "node " + n.kind, open: true, "data-node-id": n.id,
      "data-kind": n.kind, "data-depth": n.depth, "data-status": n.status },
      h("summary", { class: "nav" }, h("strong", { text: name }), " ",
        h("span", { class: "goal", text: n.goal }), " ",
        badge(n.status, good ? "good" : "bad")),
      n.reason ? h("p", { class: "reason", text: n.reason }) : null,
      h("div", { class: "timeline" }, n.timeline.map(function (t) {
        if (t.type === "pass") return passView(t);
        return h("ol", { class: "skills", "data-pass": t.pass }, t.skills.map(skill));
      })),
      n.orphan_probes.length ? h("div", { class: "probes orphan" }, n.orphan_probes.map(node))
        : null,
      n.executed.length && !isMain ? h("div", { class: "probe-observed" },
        h("strong", { text: "what the probe observed" }), steps(n.executed, "compact")) : null,
      (n.replans || []).length ? h("div", { class: "replans" }, n.replans.map(function (r, i) {
        return h("section", { class: "replan", "data-replan": i, "data-at": r.at },
          h("p", { class: "surprise" }, badge("re-entry " + (i + 1), "probe"), " after " +
            r.at + " executed call" + (r.at === 1 ? "" : "s") + ": ",
            h("span", { class: "surprise-text", text: r.surprise })),
          node(r.policy));
      })) : null);
    return el;
  }

  function truthView(vm) {
    var t = vm.hidden_truth;
    var body = t === null || t === undefined
      ? h("p", { class: "muted", text: "the environment of this trace is not available here" })
      : Object.keys(t).length === 0 ? h("p", { text: "nothing is hidden at this level" })
      : h("ul", { class: "truth" }, Object.keys(t).sort().map(function (k) {
        return h("li", { class: t[k] ? "true" : "false" }, h("code", { text: k }), " ",
          badge(t[k] ? "true" : "false", t[k] ? "good" : "muted"));
      }));
    return h("section", { id: "hidden-truth", class: "panel truth-panel", hidden: true },
      h("h2", { text: "Hidden truth (replayed from the seed)" }), body);
  }

  function renderTrace(vm, target) {
    target.textContent = "";
    var truth = truthView(vm);
    var btn = h("button", { type: "button", id: "toggle-truth", class: "toggle",
      "aria-pressed": "false", "aria-controls": "hidden-truth",
      onclick: function () { toggleTruth(btn, truth); } }, "show hidden truth");
    var tree = vm.root ? node(vm.root) : h("p", { class: "muted", text: "no policy tree" });
    add(target, [
      header(vm),
      h("div", { class: "toolbar" }, btn,
        h("button", { type: "button", class: "toggle", onclick: function () {
          setAll(target, true); } }, "expand all"),
        h("button", { type: "button", class: "toggle", onclick: function () {
          setAll(target, false); } }, "collapse all")),
      truth,
      section("policy-tree", "Policy tree", true, h("div", { class: "tree" }, tree)),
      section("trajectory", "Executed trajectory (" + vm.trajectory.length + " steps)", true,
        vm.trajectory.length ? steps(vm.trajectory) : h("p", { class: "muted",
          text: "nothing was executed" })),
    ]);
  }
  function toggleTruth(btn, truth) {
    truth.hidden = !truth.hidden;
    btn.setAttribute("aria-pressed", truth.hidden ? "false" : "true");
    btn.textContent = truth.hidden ? "show hidden truth" : "hide hidden truth";
  }
  function setAll(root, open) {
    root.querySelectorAll("details").forEach(function (d) { d.open = open; });
  }

  // -- keyboard ----------------------------------------------------------------------------
  function visible(el) { return el.getClientRects().length > 0; }
  function keys(root, extra) {
    document.addEventListener("keydown", function (ev) {
      var tag = (ev.target && ev.target.tagName) || "";
      if (ev.ctrlKey || ev.metaKey || ev.altKey || /INPUT|SELECT|TEXTAREA/.test(tag)) return;
      var nav = Array.prototype.filter.call(root.querySelectorAll("summary.nav"), visible);
      var i = nav.indexOf(document.activeElement);
      if (ev.key === "j" || (ev.key === "ArrowDown" && i >= 0)) {
        var next = nav[Math.min(nav.length - 1, i + 1)];
        if (next) { next.focus(); next.scrollIntoView({ block: "nearest" }); }
        ev.preventDefault();
      } else if (ev.key === "k" || (ev.key === "ArrowUp" && i >= 0)) {
        var prev = nav[Math.max(0, i - 1)];
        if (prev) { prev.focus(); prev.scrollIntoView({ block: "nearest" }); }
        ev.preventDefault();
      } else if (ev.key === "e") { setAll(root, true); }
      else if (ev.key === "c") { setAll(root, false); }
      else if (ev.key === "h") {
        var b = document.getElementById("toggle-truth");
        if (b) b.click();
      } else if (extra) { extra(ev); }
    });
  }

  function mountTrace(target, vm) {
    renderTrace(vm, target);
    keys(target);
    document.body.setAttribute("data-ready", "true");
  }

  // -- sweep -------------------------------------------------------------------------------
  function mountSweep(target, data, store) {
    var traces = null;
    var byId = {};
    data.episodes.forEach(function (e) { byId[e.id] = e; });
    var state = { method: "", task_type: "", level: "", status: "", cell: null,
      allLevels: false };
    function traceOf(id) {
      if (traces === null) traces = JSON.parse(store.textContent);  // parsed on first use
      return traces[String(id)];
    }
    var selects = {};
    var filters = h("form", { id: "filters", class: "filters", onsubmit: function (e) {
      e.preventDefault(); } },
      ["method", "task_type", "level", "status"].map(function (f) {
        var sel = h("select", { id: "filter-" + f.replace("_", "-"), name: f,
          onchange: function () { state[f] = sel.value; apply(); } },
          h("option", { value: "", text: "all" }),
          data.filters[f].map(function (v) { return h("option", { value: v, text: v }); }));
        selects[f] = sel;
        return h("label", null, f.replace("_", " ") + " ", sel);
      }),
      h("label", { title: "levels no episode of this sweep ran (the paper's numbers only)" },
        h("input", { type: "checkbox", id: "filter-all-levels", onchange: function (ev) {
          state.allLevels = ev.target.checked; apply(); } }), " levels without episodes"));
    var tables = h("div", { id: "tables" }, data.tables.map(tableView));
    var list = h("ol", { id: "episode-list", class: "episodes" });
    var listTitle = h("h2", { id: "episode-list-title" });
    var clear = h("button", { type: "button", class: "toggle", id: "clear-cell",
      onclick: function () { state.cell = null; apply(); } }, "all episodes");
    var traceView = h("section", { id: "trace-view", class: "trace-view", hidden: true });
    var back = h("button", { type: "button", class: "toggle", id: "back", onclick: function () {
      closeTrace(); } }, "← back to the sweep");
    var sweepView = h("div", { id: "sweep-view" },
      h("header", { class: "episode" }, h("h1", { text: "Sweep " + data.name }),
        h("p", { text: data.episodes.length + " episodes, " + data.errors + " errors. Click " +
          "a cell for its episodes, an episode for its trace. Ours beside the paper's." })),
      filters,
      section("tables-panel", "Paper-style tables", true, tables),
      section("episodes-panel", "Episodes", true, [h("div", { class: "toolbar" }, listTitle,
        clear), list]),
      data.plots.length ? section("plots", "Plots (as in nesyro report)", false,
        data.plots.map(function (p) {
          return h("figure", null, p.src ? h("img", { src: p.src, alt: p.title, loading: "lazy" })
            : h("p", { class: "error", text: p.error }), h("figcaption", { text: p.title }));
        })) : null);
    add(target, [sweepView, h("div", { id: "trace-wrap" }, traceView)]);

    function tableView(t) {
      return h("div", { class: "table-wrap", "data-key": t.key, "data-task-type":
        t.task_type || "" },
        h("h3", { text: t.title }), h("p", { class: "note", text: t.note }),
        h("table", { class: "paper-table", "data-key": t.key },
          h("thead", null, h("tr", null, t.header.map(function (c) {
            return h("th", { "data-level": c.level || "", scope: "col", text: c.text });
          }))),
          h("tbody", null, t.rows.map(function (r) {
            return h("tr", { class: r.source, "data-method": r.method || "", "data-task-type":
              r.task_type || "", "data-source": r.source }, r.cells.map(function (c, j) {
              if (!c.ids) return h("td", { "data-level": c.level || "", text: c.text });
              if (!c.ids.length) {
                return h("td", { class: "cell empty", "data-level": c.level || "",
                  "data-count": 0, "data-ids": "" }, h("span", { class: "cell-text",
                  text: c.text }), h("span", { class: "count", text: "n=0" }));
              }
              var where = r.cells.slice(0, r.cells.findIndex(function (x) {
                return x.text === r.source; })).map(function (x) { return x.text; });
              var btn = h("button", { type: "button", class: "cell-button", onclick: function () {
                state.cell = { ids: c.ids, label: t.title + " · " + where.join(" · ") + " · " +
                  t.header[j].text };
                apply(); list.scrollIntoView({ block: "start" });
              } }, h("span", { class: "cell-text", text: c.text }),
                h("span", { class: "count", text: "n=" + c.ids.length }));
              return h("td", { class: "cell", "data-level": c.level || "",
                "data-count": c.ids.length, "data-ids": c.ids.join(",") }, btn);
            }));
          }))));
    }
    function matches(e) {
      return (!state.method || e.method === state.method) &&
        (!state.task_type || e.task_type === state.task_type) &&
        (!state.level || e.level === state.level) &&
        (!state.status || e.status === state.status);
    }
    function apply() {
      tables.querySelectorAll("tr[data-method]").forEach(function (tr) {
        var m = tr.getAttribute("data-method");
        var tt = tr.getAttribute("data-task-type");
        tr.hidden = (!!state.method && m !== state.method) ||
          (!!state.task_type && tt !== state.task_type && tt !== "Total");
      });
      tables.querySelectorAll(".table-wrap").forEach(function (w) {
        var tt = w.getAttribute("data-task-type");
        w.hidden = !!state.task_type && !!tt && tt !== state.task_type;
      });
      tables.querySelectorAll("[data-level]").forEach(function (c) {
        var lv = c.getAttribute("data-level");
        c.hidden = !!lv && ((!!state.level && lv !== state.level) ||
          (!state.allLevels && data.filters.level.indexOf(lv) < 0));
      });
      var pool = state.cell ? state.cell.ids.map(function (id) { return byId[id]; })
        : data.episodes;
      var shown = pool.filter(matches);
      listTitle.textContent = (state.cell ? state.cell.label : "all episodes") + " — " +
        shown.length + " of " + pool.length + " shown";
      clear.hidden = !state.cell;
      list.textContent = "";
      var frag = document.createDocumentFragment();
      shown.forEach(function (e) { frag.appendChild(episodeItem(e)); });
      list.appendChild(frag);
    }
    function episodeItem(e) {
      var state_ = e.status === "error" ? "bad" : e.sr ? "good" : "warn";
      return h("li", { class: "episode-item " + state_, "data-id": e.id, "data-method": e.method,
        "data-status": e.status },
        h("button", { type: "button", class: "episode-link", onclick: function () {
          openTrace(e.id); } },
          h("code", { text: e.method }), " ", e.task + " · " + e.level + " · seed " + e.seed,
          " ", badge(e.status === "error" ? "error" : e.sr ? "success" : "failure", state_),
          " ", h("span", { class: "muted", text: "GC " + fmt(e.gc, 2) + " · IA " + fmt(e.ia) +
            " · probes " + fmt(e.probes) })),
        e.error ? h("p", { class: "error", text: e.error }) : null,
        data.served && e.has_trace ? h("a", { href: "episode/" + e.id + ".html", target:
          "_blank", text: "standalone page" }) : null);
    }
    function openTrace(id) {
      var vm = traceOf(id);
      var e = byId[id];
      traceView.textContent = "";
      traceView.appendChild(h("div", { class: "toolbar" }, back));
      var inner = h("div", { class: "trace-root", "data-episode": id });
      traceView.appendChild(inner);
      if (vm) renderTrace(vm, inner);
      else add(inner, h("p", { class: "error", id: "episode-error", text: "episode " + id +
        " has no stored trace" + (e && e.error ? ": " + e.error : "") +
        (e && e.trace_error ? ": " + e.trace_error : "") }));
      sweepView.hidden = true;
      traceView.hidden = false;
      if (location.hash !== "#episode=" + id) history.pushState(null, "", "#episode=" + id);
      window.scrollTo(0, 0);
      back.focus();
    }
    function closeTrace() {
      traceView.hidden = true;
      sweepView.hidden = false;
      if (location.hash) history.pushState(null, "", location.pathname + location.search);
    }
    function route() {
      var m = /^#episode=(\d+)$/.exec(location.hash);
      if (m && byId[m[1]]) openTrace(Number(m[1]));
      else if (!traceView.hidden) closeTrace();
    }
    window.addEventListener("popstate", route);
    apply();
    route();
    keys(target, function (ev) {
      if (ev.key === "/") { selects.method.focus(); ev.preventDefault(); }
      else if (ev.key === "Escape" && !traceView.hidden) closeTrace();
    });
    document.body.setAttribute("data-ready", "true");
  }

  window.NesyroView = { mountTrace: mountTrace, mountSweep: mountSweep, renderTrace: renderTrace };
})();

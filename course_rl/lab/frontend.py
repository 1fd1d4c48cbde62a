"""The lab's front end: one ES module and its CSS, handed to anywidget as strings (no build step, no files).

The front end is a thin layer: it draws what the Python model sends (the
``layout`` trait: the map, sent again only after an edit; the tables, V, Q and
the policy, and the reference's, each a trait sent only when it changed; the
``view`` trait: the rest of ``LabModel.view()``, after every click; all in one
message per click)
as SVG grids and a row of controls, and sends every click back as a message
``{"type": "action", "name": ..., "id": ...}``.  It computes no value.  A grid's
SVG is built from a string only when its structure changes (map, cell size,
layer, Q shown, arrows, hatched terminals); a sweep only sets the colours and
numbers of the elements already drawn.  With a reference (``view.reference``)
a second grid, the reference's, stands beside the student's, the cells where
they differ outlined in both.

After drawing the answer to its own request it writes on the root element,
for the browser test: ``data-roundtrip-ms`` (click to the next frame after
the redraw), ``data-receive-ms`` (click to the answer's arrival),
``data-render-ms`` (the redraw), ``data-compute-ms`` (the model's work), and,
from the kernel's wall-clock stamps (the same machine's clock),
``data-inbound-ms`` (click to the kernel), ``data-kernel-ms`` (in the kernel)
and ``data-outbound-ms`` (kernel to the redraw's start).

Kept as Python strings so the wheel needs no package data (tests/test_release.py).
"""

ESM = r"""
const STOPS = ["#a50026", "#d73027", "#f46d43", "#fdae61", "#fee08b", "#ffffbf",
               "#d9ef8b", "#a6d96a", "#66bd63", "#1a9850", "#006837"];  // matplotlib's RdYlGn
const VECTORS = {"←": [-1, 0], "→": [1, 0], "↑": [0, -1], "↓": [0, 1]};
const SVGNS = "http://www.w3.org/2000/svg";

function hex(c) { return [1, 3, 5].map(i => parseInt(c.slice(i, i + 2), 16)); }
function colour(level) {
  const x = Math.min(1, Math.max(0, level)) * (STOPS.length - 1);
  const i = Math.min(STOPS.length - 2, Math.floor(x)), f = x - i;
  const a = hex(STOPS[i]), b = hex(STOPS[i + 1]);
  return `rgb(${a.map((v, k) => Math.round(v + f * (b[k] - v))).join(",")})`;
}
function fmt(v, d) {
  if (typeof v === "string") return v;  // "nan", "inf", "-inf" from the model
  const t = v.toFixed(d);
  return /^-0(\.0*)?$/.test(t) ? t.slice(1) : t;
}
const ENTITIES = {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;"};
function esc(s) { return String(s).replace(/[&<>"]/g, c => ENTITIES[c]); }
function level(v, lo, hi) { return typeof v === "number" ? (v - lo) / (hi - lo) : 0.5; }

function el(tag, attrs, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "text") node.textContent = v; else node.setAttribute(k, v);
  }
  for (const child of children) node.append(child);
  return node;
}

// One grid: its SVG is built from a string when its structure changes (the map, the cell size, the layer,
// Q shown or not, the arrows, which terminal cells are hatched); otherwise a redraw only sets the colours,
// numbers and outlines of the elements already there (a sweep changes nothing else).
// As the plots mark a terminal cell (while its value is 0): grey, hatched, its label (or "end") instead of 0.
function cellMarked(cell, v, q) {
  return cell.terminal && (v === null || (typeof v === "number" && Math.abs(v) < 1e-12)) &&
         (q === null || q.every(x => typeof x === "number" && Math.abs(x) < 1e-12));
}

function gridSvg(layout, side, view, cs) {
  const W = layout.n_cols * cs, H = layout.n_rows * cs;
  const parts = [];
  parts.push(`<svg xmlns="${SVGNS}" class="crl-svg" width="${W}" height="${H}" viewBox="0 0 ${W} ${H}">`);
  parts.push(`<defs><pattern id="crl-hatch" width="8" height="8" patternUnits="userSpaceOnUse" ` +
             `patternTransform="rotate(45)"><rect width="8" height="8" fill="#dbdbdb"/>` +
             `<line x1="0" y1="0" x2="0" y2="8" stroke="#999" stroke-width="2"/></pattern>` +
             `<marker id="crl-head" viewBox="0 0 10 10" refX="7" refY="5" markerWidth="3.2" markerHeight="3.2" ` +
             `orient="auto-start-reverse"><path d="M0,0 L10,5 L0,10 z" fill="#111"/></marker></defs>`);
  const font = Math.max(9, Math.round(cs * 0.22)), small = Math.max(7, Math.round(cs * 0.15));
  for (const cell of layout.cells) {
    const x = cell.col * cs, y = cell.row * cs, cx = x + cs / 2, cy = y + cs / 2, s = cell.state;
    parts.push(`<g class="crl-cell" data-row="${cell.row}" data-col="${cell.col}" data-kind="${cell.kind}"` +
               (s === null ? "" : ` data-state="${s}"`) + `>`);
    if (s === null) {
      parts.push(`<rect x="${x}" y="${y}" width="${cs}" height="${cs}" fill="#404040"/></g>`);
      continue;
    }
    const v = side.values ? side.values[s] : null;
    const q = side.q ? side.q[s] : null;
    const marked = cellMarked(cell, v, q);
    if (marked) {
      parts.push(`<rect x="${x}" y="${y}" width="${cs}" height="${cs}" fill="url(#crl-hatch)"/>` +
                 `<text class="crl-terminal" x="${cx}" y="${cy}" font-size="${font + 2}">` +
                 `${esc(cell.label || "end")}</text>`);
    } else if (view.show_q && q) {
      const corners = {"←": [[x, y], [x, y + cs]], "→": [[x + cs, y], [x + cs, y + cs]],
                       "↑": [[x, y], [x + cs, y]], "↓": [[x, y + cs], [x + cs, y + cs]]};
      layout.arrows.forEach((glyph, a) => {
        const c = corners[glyph];
        if (!c) return;
        const points = `${cx},${cy} ${c[0][0]},${c[0][1]} ${c[1][0]},${c[1][1]}`;
        parts.push(`<polygon class="crl-q" data-state="${s}" data-action="${a}" points="${points}" ` +
                   `stroke="#fff" stroke-width="0.6"/>`);
        if (cs >= 44) {
          const [dx, dy] = VECTORS[glyph];
          parts.push(`<text class="crl-qv" data-state="${s}" data-action="${a}" x="${cx + dx * cs * 0.29}" ` +
                     `y="${cy + dy * cs * 0.34}" font-size="${Math.max(7, Math.round(cs * 0.13))}"></text>`);
        }
      });
    } else {
      parts.push(`<rect class="crl-vcell" data-state="${s}" x="${x}" y="${y}" width="${cs}" height="${cs}" ` +
                 `fill="#ebebeb"/>`);
      if (v !== null)
        parts.push(`<text class="crl-v" data-state="${s}" x="${cx}" y="${cy + cs * 0.28}" font-size="${font}"></text>`);
    }
    if (cell.label && !marked)
      parts.push(`<text class="crl-label" x="${x + 3}" y="${y + small + 3}" font-size="${small + 3}">` +
                 `${esc(cell.label)}</text>`);
    if (cell.reward !== null && cell.reward !== undefined)
      parts.push(`<text class="crl-reward" x="${x + cs - 3}" y="${y + small + 1}" font-size="${small}">` +
                 `r ${+cell.reward.toPrecision(3)}</text>`);
    const pi = side.policy ? side.policy[s] : null;
    if (pi && !cell.terminal) {
      const shown = pi.map((p, a) => [p, a])
        .filter(([p, a]) => typeof p === "number" && p > 1e-9 && VECTORS[layout.arrows[a]]);
      const single = shown.length === 1;
      const ay = view.show_q ? cy : cy - cs * 0.1;
      for (const [p, a] of shown) {
        const [dx, dy] = VECTORS[layout.arrows[a]];
        // As long as its probability (plotting.draw_policy_arrows); shorter over Q's numbers.
        const len = (0.12 + 0.3 * p) * cs * (view.show_q ? 0.55 : 1);
        const x0 = single ? cx - dx * len / 2 : cx, y0 = single ? ay - dy * len / 2 : ay;
        parts.push(`<line class="crl-arrow" data-action="${a}" data-p="${p}" x1="${x0}" y1="${y0}" ` +
                   `x2="${x0 + dx * len}" y2="${y0 + dy * len}" stroke="#111" ` +
                   `stroke-width="${(1 + 2.5 * p).toFixed(2)}" marker-end="url(#crl-head)"/>`);
      }
    }
    parts.push(`<rect class="crl-diffmark" data-state="${s}" x="${x + 2}" y="${y + 2}" width="${cs - 4}" ` +
               `height="${cs - 4}" visibility="hidden"/>`);
    parts.push(`</g>`);
  }
  const rule = (x1, y1, x2, y2) => `<line x1="${x1}" y1="${y1}" x2="${x2}" y2="${y2}" stroke="#fff" stroke-width="2"/>`;
  for (let r = 0; r <= layout.n_rows; r++) parts.push(rule(0, r * cs, W, r * cs));
  for (let c = 0; c <= layout.n_cols; c++) parts.push(rule(c * cs, 0, c * cs, H));
  parts.push(`</svg>`);
  return parts.join("");
}

class Grid {
  constructor(box) { this.box = box; this.key = null; }

  update(layout, layoutId, side, view, cs) {
    const marks = layout.cells.map(cell => cell.state === null ? 0 :
      +cellMarked(cell, side.values ? side.values[cell.state] : null, side.q ? side.q[cell.state] : null));
    const key = JSON.stringify([layoutId, cs, view.show_q, side.values === null, side.q === null, marks,
                                side.policy]);
    if (key !== this.key) {
      this.key = key;
      this.box.innerHTML = gridSvg(layout, side, view, cs);
      this.svg = this.box.firstChild;
      const byState = (selector) => {
        const found = {};
        for (const node of this.svg.querySelectorAll(selector)) (found[node.dataset.state] ||= []).push(node);
        return found;
      };
      this.rects = byState("rect.crl-vcell");
      this.texts = byState("text.crl-v");
      this.polys = byState("polygon.crl-q");
      this.qtexts = byState("text.crl-qv");
      this.marks = byState("rect.crl-diffmark");
      this.agent = null;
      this.differ = new Set();
      this.values = {};
    }
    const [lo, hi] = view.vrange, d = view.decimals;
    const set = (node, name, value) => { if (node.getAttribute(name) !== value) node.setAttribute(name, value); };
    if (side.values) {
      for (const [s, [rect]] of Object.entries(this.rects)) {
        const v = side.values[s], lv = level(v, lo, hi);
        set(rect, "fill", colour(lv));
        const text = this.texts[s] && this.texts[s][0];
        if (text) {
          const shown = fmt(v, d);
          if (text.textContent !== shown) text.textContent = shown;
          set(text, "fill", Math.abs(lv - 0.5) > 0.38 ? "#fff" : "#000");
          set(text, "data-v", String(v));
        }
      }
    }
    if (side.q) {
      for (const [s, polys] of Object.entries(this.polys)) {
        const q = side.q[s];
        const texts = this.qtexts[s] || [];
        polys.forEach((poly, i) => {
          const a = +poly.dataset.action, lv = level(q[a], lo, hi);
          set(poly, "fill", colour(lv));
          set(poly, "data-q", String(q[a]));
          const text = texts[i];
          if (text) {
            const shown = fmt(q[a], d);
            if (text.textContent !== shown) text.textContent = shown;
            set(text, "fill", Math.abs(lv - 0.5) > 0.38 ? "#fff" : "#000");
          }
        });
      }
    }
    const differ = new Set((side.differ || []).map(String));
    for (const s of new Set([...differ, ...this.differ]))
      if (this.marks[s]) set(this.marks[s][0], "visibility", differ.has(s) ? "visible" : "hidden");
    this.differ = differ;
    const pos = view.layer === "agent" ? side.position : null;
    if (pos) {
      if (!this.agent) {
        this.agent = document.createElementNS(SVGNS, "circle");
        this.agent.setAttribute("class", "crl-agent");
        this.svg.append(this.agent);
      }
      const [r, c] = pos, look = side.ended ? ["none", "#1f4e99", "3"] : ["#1f4e99", "#fff", "2"];
      set(this.agent, "cx", String(c * cs + cs / 2));
      set(this.agent, "cy", String(r * cs + cs / 2));
      set(this.agent, "r", String(cs * (view.show_q ? 0.1 : 0.16)));  // smaller over Q's numbers
      set(this.agent, "fill", look[0]);
      set(this.agent, "stroke", look[1]);
      set(this.agent, "stroke-width", look[2]);
    } else if (this.agent) {
      this.agent.remove();
      this.agent = null;
    }
  }
}

function curveSvg(all) {
  const returns = all.filter(v => typeof v === "number");
  const W = 250, H = 150, L = 38, B = 22, T = 16;
  const parts = [`<svg xmlns="${SVGNS}" class="crl-curve" width="${W}" height="${H}">`];
  const label = (x, y, anchor, text) =>
    `<text class="crl-axis" x="${x}" y="${y}" text-anchor="${anchor}">${text}</text>`;
  parts.push(label(W / 2, 11, "middle", "return per episode"));
  if (returns.length) {
    let lo = Math.min(...returns), hi = Math.max(...returns);
    if (lo === hi) { lo -= 1; hi += 1; }
    const n = returns.length, px = i => L + (n === 1 ? 0.5 : i / (n - 1)) * (W - L - 6);
    const py = v => T + (1 - (v - lo) / (hi - lo)) * (H - T - B);
    const line = (pairs, look) =>
      `<polyline fill="none" ${look} points="${pairs.map(([i, v]) => `${px(i)},${py(v)}`).join(" ")}"/>`;
    parts.push(line(returns.map((v, i) => [i, v]), `stroke="#9bb8e0" stroke-width="1"`));
    const w = Math.min(10, n), avg = [];
    let sum = 0;
    returns.forEach((v, i) => { sum += v; if (i >= w) sum -= returns[i - w]; if (i >= w - 1) avg.push([i, sum / w]); });
    parts.push(line(avg, `stroke="#1f4e99" stroke-width="2"`));
    parts.push(label(L - 3, T + 4, "end", +hi.toPrecision(3)), label(L - 3, H - B, "end", +lo.toPrecision(3)));
    parts.push(label(W - 6, H - 6, "end", `episode ${n} (dark: mean of the last ${w})`));
  } else {
    parts.push(label(W / 2, H / 2, "middle", "no episode yet"));
  }
  parts.push(`<line x1="${L}" y1="${T}" x2="${L}" y2="${H - B}" stroke="#888"/>` +
             `<line x1="${L}" y1="${H - B}" x2="${W - 6}" y2="${H - B}" stroke="#888"/></svg>`);
  return parts.join("");
}

function render({ model, el: root }) {
  const box = el("div", {class: "crl-lab"});
  root.append(box);
  let counter = 0, pending = null;
  const send = (action) => {
    counter += 1;
    pending = {id: `c${counter}`, t0: performance.now()};
    pending.epoch = performance.timeOrigin + pending.t0;
    model.send(Object.assign({type: "action", id: pending.id}, action));
  };
  const button = (name, text, extra) => {
    const b = el("button", {type: "button", "data-action": name, text});
    b.addEventListener("click", () => send(Object.assign({name}, extra ? extra() : {})));
    return b;
  };
  const slider = (field, text, min, max, step) => {
    const input = el("input", {type: "range", min, max, step, "data-field": field});
    const shown = el("span", {class: "crl-num"});
    input.addEventListener("input", () => { shown.textContent = input.value; });
    input.addEventListener("change", () => send({name: "set", field, value: parseFloat(input.value)}));
    return [el("label", {class: "crl-slider"}, text + " ", input, shown), input, shown];
  };

  const head = el("div", {class: "crl-head"});
  const refNote = el("div", {class: "crl-refnote"});
  const gridBox = el("div", {class: "crl-grid crl-you"});
  const youCaption = el("div", {class: "crl-caption"});
  const refBox = el("div", {class: "crl-grid crl-ref"});
  const refCaption = el("div", {class: "crl-caption"});
  const refMessage = el("div", {class: "crl-refmessage"});
  const refPanel = el("div", {class: "crl-panel crl-refpanel"}, refCaption, refBox, refMessage);
  const compare = el("div", {class: "crl-compare"});
  const curveBox = el("div", {class: "crl-curvebox"});
  const agentText = el("div", {class: "crl-transition"});
  const dpText = el("div", {class: "crl-dpstats"});
  const side = el("div", {class: "crl-side"}, dpText, curveBox, agentText);
  const youPanel = el("div", {class: "crl-panel"}, youCaption, gridBox);
  const grids = el("div", {class: "crl-grids"}, el("div", {class: "crl-pair"}, youPanel, refPanel), compare);
  box.append(head, refNote, el("div", {class: "crl-body"}, grids, side));
  const you = new Grid(gridBox), ref = new Grid(refBox);
  let layoutSeen = null, layoutId = 0, curveKey = null;

  const dpRow = el("div", {class: "crl-row"}, el("b", {text: "DP "}),
    button("sweep", "sweep"), button("evaluate", "evaluate"), button("improve", "improve"),
    button("value_iteration", "value iteration"), button("reset", "reset"));
  const dpWhy = el("div", {class: "crl-why"});
  const algorithm = el("select", {"data-field": "algorithm"});
  algorithm.addEventListener("change", () => send({name: "set", field: "algorithm", value: algorithm.value}));
  const nInput = el("input", {type: "number", min: 1, max: 5000, value: 100, class: "crl-n", "data-field": "episodes"});
  const [epsLabel, epsInput, epsShown] = slider("epsilon", "ε", 0, 1, 0.01);
  const [alphaLabel, alphaInput, alphaShown] = slider("alpha", "α", 0.01, 1, 0.01);
  const agentRow = el("div", {class: "crl-row"}, el("b", {text: "Agent "}), algorithm,
    button("agent_step", "step"), button("agent_episode", "episode"),
    button("agent_episodes", "N episodes", () => ({n: parseInt(nInput.value, 10)})), nInput,
    button("agent_reset", "reset agent"), epsLabel, alphaLabel);
  const agentWhy = el("div", {class: "crl-why"});
  const tool = el("select", {"data-field": "tool"});
  const tools = [["off", "edit: off"], ["cycle", "click: empty/wall/pit/goal"], ["reward", "click: set reward"]];
  for (const [value, text] of tools) tool.append(el("option", {value, text}));
  const reward = el("input", {type: "number", step: "any", value: "-1", class: "crl-n", "data-field": "reward"});
  const [gammaLabel, gammaInput, gammaShown] = slider("gamma", "γ", 0, 1, 0.01);
  const [slipLabel, slipInput, slipShown] = slider("slip", "slip", 0, 1, 0.05);
  const layer = el("select", {"data-field": "layer"});
  for (const [value, text] of [["dp", "show: DP"], ["agent", "show: agent"]]) layer.append(el("option", {value, text}));
  layer.addEventListener("change", () => send({name: "set", field: "layer", value: layer.value}));
  const showQ = el("input", {type: "checkbox", "data-field": "show_q"});
  showQ.addEventListener("change", () => send({name: "set", field: "show_q", value: showQ.checked}));
  const editRow = el("div", {class: "crl-row"}, el("b", {text: "Grid "}), tool, reward, gammaLabel, slipLabel,
    layer, el("label", {}, showQ, " Q"), button("reload", "reload code"));
  const editWhy = el("div", {class: "crl-why"});
  const message = el("div", {class: "crl-message", role: "status"});
  box.append(dpRow, dpWhy, agentRow, agentWhy, editRow, editWhy, message);

  gridBox.addEventListener("click", (event) => {
    const cell = event.target.closest ? event.target.closest(".crl-cell") : null;
    if (!cell || tool.value === "off") return;
    send({name: "edit", tool: tool.value, row: parseInt(cell.dataset.row, 10), col: parseInt(cell.dataset.col, 10),
          reward: reward.value});
  });

  const setIfIdle = (input, shown, value) => {
    if (document.activeElement !== input) { input.value = value; if (shown) shown.textContent = value; }
  };
  const why = (node, reasons) => {
    const lines = [...new Set(reasons.filter(Boolean))];
    node.textContent = lines.join("  ·  ");
    node.style.display = lines.length ? "" : "none";
  };

  function draw() {
    const light = model.get("view"), layout = model.get("layout");
    if (!light || !layout || !layout.cells) return;
    const t0 = performance.now();
    if (layout !== layoutSeen) { layoutSeen = layout; layoutId += 1; }  // a new map: the grids are built again
    // The tables come in traits of their own (sent only when changed); "yours": the reference's equals yours.
    const view = Object.assign({}, light, {values: model.get("values"), q: model.get("q"),
                                           policy: model.get("policy")});
    const reference = Object.assign({status: "off", line: ""}, light.reference || {});
    for (const key of ["values", "q", "policy"]) {
      const theirs = model.get(`ref_${key}`);
      reference[key] = theirs === "yours" ? view[key] : theirs;
    }
    const twin = reference.status === "shown";
    // Cells as large as fit 600 px (420 px each with the reference's grid beside), at most 64 px (84 px with
    // Q's four numbers per cell), at least 34 px.
    const budget = twin ? 420 : 600;
    const cs = Math.max(34, Math.min(view.show_q ? 84 : 64,
                                     Math.floor(budget / Math.max(layout.n_rows, layout.n_cols))));
    head.innerHTML = `<span class="crl-title">${esc(view.title)}</span> ` +
                     `<span class="crl-impl">code: ${esc(view.implementation)}</span>`;
    you.update(layout, layoutId, {values: view.values, q: view.q, policy: view.policy,
                                  position: view.agent.position, ended: view.agent.ended,
                                  differ: twin ? reference.differ : []}, view, cs);
    refNote.textContent = twin ? "" : reference.line;
    refNote.style.display = twin || !reference.line ? "none" : "";
    refPanel.style.display = twin ? "" : "none";
    compare.style.display = twin ? "" : "none";
    const caption = (node, text) => {  // one line as wide as the grid (the two grids stay level), all of it on hover
      node.textContent = text;
      node.title = text;
      node.style.maxWidth = `${layout.n_cols * cs}px`;
    };
    caption(youCaption, `your code: ${view.implementation}`);
    youCaption.style.display = twin ? "" : "none";
    if (twin) {
      ref.update(layout, layoutId, reference, view, cs);
      const ownTitle = `${view.title.slice(view.title.indexOf(": ") + 2)}`;
      const extra = reference.title !== ownTitle ? `; ${reference.title}` : "";
      caption(refCaption, `reference: ${reference.label}${extra}`);
      refMessage.textContent = reference.message_kind === "info" ? "" : reference.message;
      refMessage.className = `crl-refmessage crl-${reference.message_kind}`;
      compare.textContent = reference.compare;
    }
    const returns = view.agent.returns;
    const newCurve = `${returns.length}/${returns.length ? returns[returns.length - 1] : ""}`;
    if (newCurve !== curveKey) { curveKey = newCurve; curveBox.innerHTML = curveSvg(returns); }
    const dp = view.dp;
    dpText.textContent = `DP: ${dp.what}` +
      (dp.max_change === null ? "" : `; max change ${Number(dp.max_change).toPrecision(4)}`);
    dpText.dataset.sweeps = dp.sweeps;
    dpText.dataset.maxChange = dp.max_change === null ? "" : dp.max_change;
    agentText.textContent = `${view.params.algorithms[view.agent.algorithm]}: ${view.agent.episodes} episodes, ` +
      `${view.agent.steps} steps` + (view.agent.last ? `; last: ${view.agent.last}` : "");
    const p = view.params;
    if (algorithm.options.length === 0)
      for (const [value, text] of Object.entries(p.algorithms)) algorithm.append(el("option", {value, text}));
    algorithm.value = p.algorithm;
    layer.value = view.layer;
    showQ.checked = view.show_q;
    setIfIdle(epsInput, epsShown, p.epsilon);
    setIfIdle(alphaInput, alphaShown, p.alpha);
    setIfIdle(gammaInput, gammaShown, p.gamma);
    setIfIdle(slipInput, slipShown, p.slip === null ? 0 : p.slip);
    const disabled = view.disabled;
    for (const b of box.querySelectorAll("button[data-action]")) {
      const reason = disabled[b.dataset.action];
      b.disabled = Boolean(reason);
      b.title = reason || "";
    }
    const noEdit = Boolean(disabled.edit);
    for (const input of [tool, reward, slipInput]) { input.disabled = noEdit; input.title = disabled.edit || ""; }
    why(dpWhy, ["sweep", "evaluate", "improve", "value_iteration"].map(k => disabled[k]));
    why(agentWhy, ["agent_step", "agent_episode", "agent_episodes"].map(k => disabled[k]));
    why(editWhy, [disabled.edit]);
    message.textContent = view.message;
    message.className = `crl-message crl-${view.message_kind}`;
    box.dataset.seq = view.seq;
    const renderMs = performance.now() - t0;
    if (pending && view.answer_to === pending.id) {
      const started = pending.t0, id = pending.id, pending_epoch = pending.epoch;
      pending = null;
      box.dataset.renderMs = renderMs.toFixed(2);
      box.dataset.receiveMs = (t0 - started).toFixed(2);  // click to the answer's arrival (kernel and comms)
      box.dataset.computeMs = view.compute_ms;
      if (view.kernel_in !== undefined) {  // the kernel's wall clock: the same machine's
        box.dataset.inboundMs = (view.kernel_in - pending_epoch).toFixed(2);
        box.dataset.kernelMs = (view.kernel_out - view.kernel_in).toFixed(2);
        box.dataset.outboundMs = (performance.timeOrigin + t0 - view.kernel_out).toFixed(2);
      }
      requestAnimationFrame(() => {
        box.dataset.roundtripMs = (performance.now() - started).toFixed(2);
        box.dataset.answered = id;
      });
    }
  }
  model.on("change:view", draw);  // one message per click sets layout (when the map changed) and view together
  draw();
  return () => model.off("change:view", draw);
}

export default { render };
"""

CSS = """
.crl-lab { font-family: system-ui, sans-serif; font-size: 13px; color: #222; }
.crl-head { margin: 2px 0 6px; }
.crl-title { font-weight: 600; }
.crl-impl { color: #666; margin-left: 8px; }
.crl-body { display: flex; gap: 14px; align-items: flex-start; flex-wrap: wrap; }
.crl-svg text { text-anchor: middle; dominant-baseline: middle; font-family: system-ui, sans-serif; }
.crl-svg .crl-label { text-anchor: start; font-weight: 700; }
.crl-svg .crl-reward { text-anchor: end; fill: #333; }
.crl-svg .crl-terminal { font-weight: 700; fill: #404040; }
.crl-svg .crl-cell { cursor: pointer; }
.crl-svg .crl-diffmark { fill: none; stroke: #d4007f; stroke-width: 3; stroke-dasharray: 5 3; }
.crl-panel { display: flex; flex-direction: column; gap: 3px; }
.crl-caption { font-size: 12px; color: #444; white-space: nowrap; overflow: hidden; text-overflow: ellipsis; }
.crl-grids { display: flex; flex-direction: column; gap: 4px; }
.crl-pair { display: flex; gap: 14px; align-items: flex-start; }
.crl-refnote { color: #666; font-size: 12px; margin: 0 0 4px; }
.crl-refmessage { font-size: 12px; max-width: 430px; }
.crl-refmessage.crl-error { color: #b00020; }
.crl-refmessage.crl-missing { color: #8a6d00; }
.crl-compare { font-size: 12px; color: #5a0036; max-width: 860px; }
.crl-side { display: flex; flex-direction: column; gap: 6px; max-width: 320px; }
.crl-curve .crl-axis { font-size: 10px; fill: #555; }
.crl-transition, .crl-dpstats { font-size: 12px; }
.crl-row { display: flex; flex-wrap: wrap; gap: 6px; align-items: center; margin-top: 6px; }
.crl-row button { padding: 2px 8px; }
.crl-row button:disabled { opacity: 0.45; cursor: not-allowed; }
.crl-n { width: 60px; }
.crl-slider input { width: 90px; vertical-align: middle; }
.crl-num { display: inline-block; min-width: 32px; }
.crl-why { color: #777; font-size: 12px; margin: 2px 0 0 4px; }
.crl-message { margin-top: 6px; min-height: 1.2em; }
.crl-message.crl-error { color: #b00020; }
.crl-message.crl-missing { color: #8a6d00; }
"""

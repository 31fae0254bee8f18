/* explorers.js: the book's live explorers, over window.deltalib (deltalib.js) and the
 * plotly.js the book ships.  A classic script (it also runs from file://); it sets
 * window.deltalibExplorers with mount(element) and mountAll().
 *
 * An explorer is an element of class "deltalib-explorer" with data-explorer = kinematics,
 * stiffness, error, level2, tolerance or firmware (and optional data-config, JSON of default
 * values).  mount() builds its controls (one labelled <input> per parameter, its name the
 * parameter's, its value and unit shown beside it; a <textarea> for a pasted
 * configuration), a message line, a line saying which model and grid it uses, and one
 * plotly graph.  Every input event schedules one redraw per animation frame
 * (the latest values win); a redraw computes in the page and calls Plotly.react on the same
 * graph div, with a fixed uirevision so that the camera, zoom and legend state stay.  A
 * geometry that cannot assemble or a point outside the workspace is reported in the
 * message line and nothing is drawn for it.
 *
 * mount(element, options) also serves the JupyterLab widget (deltalib/book/explorers.py,
 * an anywidget whose ES module carries this file and deltalib.js unchanged): options.values
 * ({control name: value}) start the controls there instead of at their defaults (the
 * widget's saved state), options.onChange(values) is called after each redraw with the
 * controls' values, explorer.set(values) moves the controls and schedules a redraw, and
 * explorer.destroy() frees the graph (Plotly.purge) when the view goes away.
 */
(function (root) {
  "use strict";
  var D = root.deltalib, I = D && D.internal;
  var CONFIG = {responsive: true, displaylogo: false};
  // element ids unique on the page, also when the script is evaluated again (each widget module)

  function el(tag, attrs, text) {
    var e = document.createElement(tag);
    Object.keys(attrs || {}).forEach(function (k) { e.setAttribute(k, attrs[k]); });
    if (text !== undefined) { e.textContent = text; }
    return e;
  }
  function fmt(v, digits) { return Number(v).toFixed(digits); }
  function decimals(step) { var s = String(step); return s.indexOf(".") < 0 ? 0 : s.length - s.indexOf(".") - 1; }
  function G(v) { return {a: v.a, b: v.b, R: v.R, r: v.r}; }
  function gKey(v) { return [v.a, v.b, v.R, v.r].join(","); }
  function segments(pairs) {
    var x = [], y = [], z = [];
    pairs.forEach(function (pq) { [pq[0], pq[1], [null, null, null]].forEach(function (p) { x.push(p[0]); y.push(p[1]); z.push(p[2]); }); });
    return {x: x, y: y, z: z};
  }
  function geometryOrMessage(v) {
    try { I.geometry(G(v)); return null; } catch (e) { return e.message; }
  }

  // --- the shared frame: controls, message, model line, graph -------------------------
  function Explorer(rootEl, spec, options) {
    var self = this;
    this.root = rootEl;
    this.spec = spec;
    this.values = {};
    this.pending = false;
    this.options = options || {};
    var start = this.options.values || {};
    spec.controls.forEach(function (c) {
      if (start[c.name] === undefined || start[c.name] === null) { return; }
      if (c.options) {
        if (c.options.some(function (o) { return o[0] === start[c.name]; })) { c.value = start[c.name]; }
      } else if (isFinite(Number(start[c.name]))) {
        c.value = Math.min(c.max, Math.max(c.min, Number(start[c.name])));
      }
    });
    var id = "deltalib-x" + (root.__deltalibExplorerIds = (root.__deltalibExplorerIds || 0) + 1);
    rootEl.removeAttribute("hidden");
    rootEl.classList.add("deltalib-explorer-live");
    var title = el("p", {"class": "deltalib-explorer-title"});
    title.appendChild(el("strong", {}, spec.title));
    rootEl.appendChild(title);
    var form = el("form", {"class": "deltalib-controls", "aria-label": spec.title + " controls"});
    form.addEventListener("submit", function (ev) { ev.preventDefault(); });
    form.style.cssText = "display:flex;flex-wrap:wrap;gap:0.3em 1.2em;align-items:center;margin:0.4em 0;";
    spec.controls.forEach(function (c) {
      var cid = id + "-" + c.name;
      if (c.text) {              // a text box (a pasted configuration): redraws as it is edited
        var tw = el("div", {"class": "deltalib-text"});
        tw.style.cssText = "flex-basis:100%;display:flex;flex-direction:column;gap:0.2em;";
        tw.appendChild(el("label", {"for": cid}, c.label));
        var ta = el("textarea", {name: c.name, id: cid, rows: String(c.rows || 10), spellcheck: "false"});
        ta.value = c.value;
        ta.style.cssText = "width:100%;font-family:monospace;font-size:90%;";
        tw.appendChild(ta);
        form.appendChild(tw);
        c.input = ta;
        ta.addEventListener("input", function () { self.read(); self.schedule(); });
        return;
      }
      if (c.options) {
        var fs = el("fieldset", {"class": "deltalib-choice"});
        fs.style.cssText = "border:none;padding:0;margin:0;display:flex;flex-wrap:wrap;gap:0.2em 0.8em;align-items:center;";
        fs.appendChild(el("legend", {}, c.label));
        fs.lastChild.style.cssText = "float:left;padding:0;margin-right:0.4em;font-size:95%;";
        c.options.forEach(function (o, k) {
          var oid = cid + "-" + k;
          var inp = el("input", {type: "radio", name: c.name, id: oid, value: o[0]});
          if (o[0] === c.value) { inp.checked = true; }
          var lab = el("label", {"for": oid}, " " + o[1]);
          var span = el("span");
          span.style.cssText = "display:inline-flex;align-items:center;gap:0.2em;white-space:nowrap;";
          span.appendChild(inp); span.appendChild(lab);
          fs.appendChild(span);
          inp.addEventListener("input", function () { self.read(); self.schedule(); });
          inp.addEventListener("change", function () { self.read(); self.schedule(); });
        });
        form.appendChild(fs);
        self.values[c.name] = c.value;
        return;
      }
      var wrap = el("span", {"class": "deltalib-control"});
      wrap.style.cssText = "display:inline-flex;align-items:center;gap:0.3em;";
      var label = el("label", {"for": cid}, c.label);
      var inp = el("input", {type: "range", name: c.name, id: cid, min: c.min, max: c.max, step: c.step,
                             value: c.value, "aria-describedby": cid + "-out"});
      inp.style.width = c.width || "8em";
      var out = el("output", {"for": cid, id: cid + "-out"});
      out.style.cssText = "min-width:5.5em;font-variant-numeric:tabular-nums;";
      wrap.appendChild(label); wrap.appendChild(inp); wrap.appendChild(out);
      form.appendChild(wrap);
      c.output = out; c.input = inp;
      inp.addEventListener("input", function () { self.read(); self.schedule(); });
      inp.addEventListener("change", function () { self.read(); self.schedule(); });
    });
    rootEl.appendChild(form);
    this.message = el("p", {"class": "deltalib-message", role: "status", "aria-live": "polite"});
    this.message.style.cssText = "margin:0.2em 0;min-height:1.5em;";
    rootEl.appendChild(this.message);
    this.model = el("p", {"class": "deltalib-model"}, spec.model);
    this.model.style.cssText = "margin:0.2em 0;font-size:90%;color:#555;";
    rootEl.appendChild(this.model);
    this.graph = el("div", {"class": "deltalib-explorer-graph", id: id + "-graph"});
    this.graph.style.cssText = "width:100%;height:" + (spec.height || 520) + "px;";
    rootEl.appendChild(this.graph);
    this.read();
    this.render();
  }
  Explorer.prototype.read = function () {
    var self = this;
    this.spec.controls.forEach(function (c) {
      if (c.text) {
        self.values[c.name] = c.input.value;
      } else if (c.options) {
        var on = self.root.querySelector("input[name='" + c.name + "']:checked");
        self.values[c.name] = on ? on.value : c.value;
      } else {
        var v = parseFloat(c.input.value);
        self.values[c.name] = v;
        c.output.textContent = fmt(v, decimals(c.step)) + (c.unit ? " " + c.unit : "");
      }
    });
  };
  Explorer.prototype.schedule = function () {
    var self = this;
    if (this.pending) { return; }
    this.pending = true;
    (root.requestAnimationFrame || function (f) { return setTimeout(f, 16); })(function () {
      self.pending = false;
      self.render();
    });
  };
  Explorer.prototype.set = function (values) {
    var self = this, moved = false;
    this.spec.controls.forEach(function (c) {
      var v = values[c.name];
      if (v === undefined || v === null || v === self.values[c.name]) { return; }
      if (c.text) {
        c.input.value = String(v); moved = true;
      } else if (c.options) {
        var on = self.root.querySelector("input[name='" + c.name + "'][value='" + String(v) + "']");
        if (on) { on.checked = true; moved = true; }
      } else if (isFinite(Number(v))) {
        c.input.value = String(v); moved = true;
      }
    });
    if (moved) { this.read(); this.schedule(); }
  };
  // set one control's value without a redraw (a spec updating a control it owns)
  Explorer.prototype.setValue = function (name, value) {
    var self = this;
    this.spec.controls.forEach(function (c) {
      if (c.name === name && c.input) { c.input.value = String(value); self.values[name] = value; }
    });
  };
  Explorer.prototype.destroy = function () {
    this.destroyed = true;
    if (root.Plotly) { root.Plotly.purge(this.graph); }
  };
  Explorer.prototype.say = function (text, bad) {
    this.message.textContent = text;
    this.message.style.color = bad ? "#b00020" : "";
  };
  Explorer.prototype.render = function () {
    if (this.destroyed) { return null; }
    var t0 = (root.performance || Date).now(), fig;
    try {
      fig = this.spec.figure(this.values, this);
    } catch (e) {
      this.say(e.message, true);
      fig = this.spec.empty(this.values, e.message);
    }
    var ms = (root.performance || Date).now() - t0;
    if (fig.message !== undefined) { this.say(fig.message + (fig.timed ? " (computed in " + ms.toFixed(0) + " ms)" : ""), fig.bad); }
    fig.layout.uirevision = "deltalib-explorer";
    this.lastCompute = ms;
    var self = this;
    var drawn = root.Plotly.react(this.graph, fig.data, fig.layout, CONFIG).catch(function (e) {
      self.say("the figure could not be drawn: " + e.message, true);
    });
    if (this.options.onChange) {
      var copy = {};
      Object.keys(this.values).forEach(function (k) { copy[k] = self.values[k]; });
      this.options.onChange(copy);
    }
    return drawn;
  };

  // --- kinematics: the robot and the sections of W through P (chapter 2) ----------------
  // Two views, both 2-D (SVG, no WebGL, so an update stays cheap): from above, the section
  // of W at the height of P with the robot projected on it; from the side, the section
  // y = y_P with the robot projected on it (z down, as in the thesis).  The sections are
  // cached per geometry and height (or y), and passed to plotly as the same objects while
  // they hold, so a move of P redraws only the robot.
  // the geometry's four lengths and the point, as the kinematics, map and tolerance
  // explorers offer them (fine: steps of 0.01 cm for the lengths)
  function lengthControls(cfg, fine) {
    var s = fine ? [0.01, 0.01] : [0.5, 0.25];
    return [
      {name: "a", label: "a", unit: "cm", min: 5, max: 45, step: s[0], value: cfg.a},
      {name: "b", label: "b", unit: "cm", min: 40, max: 95, step: s[0], value: cfg.b},
      {name: "R", label: "R", unit: "cm", min: 5, max: 30, step: s[1], value: cfg.R},
      {name: "r", label: "r", unit: "cm", min: 2, max: 15, step: s[1], value: cfg.r}
    ];
  }
  function pointControls(cfg) {
    return [
      {name: "x", label: "x", unit: "cm", min: -60, max: 60, step: 0.5, value: cfg.x},
      {name: "y", label: "y", unit: "cm", min: -60, max: 60, step: 0.5, value: cfg.y},
      {name: "z", label: "z", unit: "cm", min: 0, max: 140, step: 0.1, value: cfg.z}
    ];
  }

  var LINKS = [["base", "#444", 5], ["proximal links a", "#1f77b4", 6], ["distal links b", "#ff7f0e", 3], ["platform r", "#2ca02c", 5]];
  function robotLines(v) {
    var k = I.robotPoints(G(v), [v.x, v.y, v.z]), w = v.r / 3.0;
    var A = k.A, B = k.B, C = k.C, F = k.F;
    function off(p, i, s) { return [p[0] + s * w * F[i][0], p[1] + s * w * F[i][1], p[2]]; }
    var base = [], prox = [], dist = [], plat = [], ring = [];
    for (var i = 0; i < 3; i++) {
      base.push([A[i], A[(i + 1) % 3]]);
      prox.push([A[i], B[i]]);
      for (var s = -1; s <= 1; s += 2) { dist.push([off(B[i], i, s), off(C[i], i, s)]); ring.push(off(C[i], i, s)); }
    }
    for (var j = 0; j < 6; j++) { plat.push([ring[j], ring[(j + 1) % 6]]); }
    return {lines: [segments(base), segments(prox), segments(dist), segments(plat)], theta: k.theta};
  }
  function kinematicsSpec(cfg) {
    var box = cfg.box || [40, 40, 30], n = cfg.section_n || 81;
    var memo = {box: {}, top: {key: null}, side: {key: null}};
    // A section of W as a small image (one pixel per grid point, light blue inside),
    // drawn by plotly as a layout image under the robot: a background that the data
    // updates of a move of P leave alone.  row(i) gives the i-th row from the image's top.
    function sectionImage(width, rows, test) {
      var canvas = document.createElement("canvas");
      canvas.width = width; canvas.height = rows;
      var ctx = canvas.getContext("2d"), img = ctx.createImageData(width, rows), d = img.data;
      for (var i = 0; i < rows; i++) {
        for (var j = 0; j < width; j++) {
          if (test(i, j)) { var o = 4 * (i * width + j); d[o] = 198; d[o + 1] = 219; d[o + 2] = 239; d[o + 3] = 255; }
        }
      }
      ctx.putImageData(img, 0, 0);
      return canvas.toDataURL("image/png");
    }
    function sectionTop(g, v, ext) {
      var key = gKey(v) + "|" + v.z;
      if (memo.top.key !== key) {
        var xs = I.linspace(-ext, ext, n);
        var src = sectionImage(n, n, function (i, j) { return inside(g, xs[j], xs[n - 1 - i], v.z); });
        memo.top = {key: key, image: {source: src, xref: "x", yref: "y", x: -ext, y: ext, sizex: 2 * ext, sizey: 2 * ext,
                    xanchor: "left", yanchor: "top", sizing: "stretch", layer: "below"}};
      }
      return memo.top.image;
    }
    function sectionSide(g, v, ext, zmax) {
      var key = gKey(v) + "|" + v.y;
      if (memo.side.key !== key) {
        var xs = I.linspace(-ext, ext, n), zs = I.linspace(0, zmax, n);
        var src = sectionImage(n, n, function (i, j) { return inside(g, xs[j], v.y, zs[i]); });
        memo.side = {key: key, image: {source: src, xref: "x2", yref: "y2", x: -ext, y: 0, sizex: 2 * ext, sizey: zmax,
                     xanchor: "left", yanchor: "top", sizing: "stretch", layer: "below"}};
      }
      return memo.side.image;
    }
    function inside(g, x, y, z) { return I.h(g, x, y, z, 0) <= 0 && I.h(g, x, y, z, 1) <= 0 && I.h(g, x, y, z, 2) <= 0; }
    function rect(x0, x1, y0, y1) { return {x: [x0, x1, x1, x0, x0], y: [y0, y0, y1, y1, y0]}; }
    function layout(v, title, images) {
      var ext = Math.max(v.R, v.r) + v.a + 0.6 * v.b, zmax = v.a + v.b;
      return {images: images || [], title: {text: title, font: {size: 14}}, height: 560, margin: {l: 55, r: 10, t: 50, b: 45},
              showlegend: false,
              xaxis: {domain: [0, 0.46], title: {text: "x (cm), seen from above"}, range: [-ext, ext]},
              yaxis: {title: {text: "y (cm)"}, scaleanchor: "x", scaleratio: 1, range: [-ext, ext]},
              xaxis2: {domain: [0.54, 1], title: {text: "x (cm), seen from the side (section y = y_P)"}, range: [-ext, ext], anchor: "y2"},
              yaxis2: {title: {text: "z (cm, down)"}, scaleanchor: "x2", scaleratio: 1, range: [zmax, -0.25 * zmax], anchor: "x2"}};
    }
    function traces(v, g, robot, home) {
      var ext = Math.max(v.R, v.r) + v.a + 0.6 * v.b;
      var t = [];
      var hx = box[0] / 2, hy = box[1] / 2, hz = box[2] / 2;
      var top = Math.abs(v.z - home[2]) <= hz ? rect(-hx, hx, -hy, hy) : {x: [], y: []};
      var side = Math.abs(v.y) <= hy ? rect(-hx, hx, home[2] - hz, home[2] + hz) : {x: [], y: []};
      t.push({type: "scatter", mode: "lines", x: top.x, y: top.y, xaxis: "x", yaxis: "y", name: "case-study box",
              legendgroup: "box", line: {color: "crimson", width: 2, dash: "dot"}, hoverinfo: "skip"});
      t.push({type: "scatter", mode: "lines", x: side.x, y: side.y, xaxis: "x2", yaxis: "y2", name: "case-study box",
              legendgroup: "box", showlegend: false, line: {color: "crimson", width: 2, dash: "dot"}, hoverinfo: "skip"});
      LINKS.forEach(function (l, k) {
        var d = robot ? robot.lines[k] : {x: [], y: [], z: []};
        t.push({type: "scatter", mode: "lines", x: d.x, y: d.y, xaxis: "x", yaxis: "y", name: l[0], legendgroup: l[0],
                line: {color: l[1], width: l[2]}, hoverinfo: "skip"});
        t.push({type: "scatter", mode: "lines", x: d.x, y: d.z, xaxis: "x2", yaxis: "y2", name: l[0], legendgroup: l[0],
                showlegend: false, line: {color: l[1], width: l[2]}, hoverinfo: "skip"});
      });
      var px = robot ? [v.x] : [], py = robot ? [v.y] : [], pz = robot ? [v.z] : [];
      t.push({type: "scatter", mode: "markers", x: px, y: py, xaxis: "x", yaxis: "y", name: "P", legendgroup: "P",
              marker: {size: 9, color: "crimson"}, hovertemplate: "P = (%{x:.2f}, %{y:.2f})<extra></extra>"});
      t.push({type: "scatter", mode: "markers", x: px, y: pz, xaxis: "x2", yaxis: "y2", name: "P", legendgroup: "P",
              showlegend: false, marker: {size: 9, color: "crimson"}, hovertemplate: "P: x = %{x:.2f}, z = %{y:.2f}<extra></extra>"});
      return t;
    }
    return {
      title: "Kinematics explorer: the robot, theta and the sections of W through P",
      model: "Closed-form kinematic model (inverse kinematics: the root with the smaller |theta|); the robot drawn at P " +
             "from above and from the side over the sections of W through P, each on an " + n + " x " + n + " grid, with the " +
             "case study's " + box.join(" x ") + " box about home. The box test: its eight corners (eq. 2.41) and the whole " +
             "box (21 x 21 x 21 grid refined by gradient ascent). Colours: W light blue, base grey, proximal links a blue, " +
             "distal links b orange, platform r green, P red, the box red dotted.",
      height: 560,
      controls: lengthControls(cfg, false).concat(pointControls(cfg)),
      empty: function (v, why) {
        var t = [{type: "scatter", x: [], y: [], xaxis: "x", yaxis: "y"}, {type: "scatter", x: [], y: [], xaxis: "x2", yaxis: "y2"}];
        return {data: t, layout: layout(v, "nothing to draw: " + why, [])};
      },
      figure: function (v) {
        var bad = geometryOrMessage(v);
        if (bad) { throw new Error(bad); }
        var g = I.geometry(G(v)), home = I.home(g), key = gKey(v);
        if (!memo.box[key]) { memo.box = {}; memo.box[key] = I.boxCheck(g, box, home, 21); }
        var chk = memo.box[key];
        var fits = "the " + box.join(" x ") + " box about home: eight corners inside W " + (chk.corners_inside ? "yes" : "no") +
                   ", whole box inside W " + (chk.box_inside ? "yes" : "no");
        var robot = null, msg, isBad = false;
        try { robot = robotLines(v); } catch (e) { msg = e.message; isBad = true; }
        if (robot) {
          msg = "theta = (" + robot.theta.map(function (t) { return (t * 180 / Math.PI).toFixed(3); }).join(", ") + ") deg; home z = " +
                home[2].toFixed(3) + " cm; " + fits;
        } else {
          msg = msg + ". Nothing is drawn for it; " + fits;
        }
        var title = "P = (" + v.x.toFixed(2) + ", " + v.y.toFixed(2) + ", " + v.z.toFixed(2) + ") cm; G = (" +
                    [v.a, v.b, v.R, v.r].join(", ") + ") cm";
        var ext = Math.max(v.R, v.r) + v.a + 0.6 * v.b;
        var images = [sectionTop(g, v, ext), sectionSide(g, v, ext, v.a + v.b)];
        return {data: traces(v, g, robot, home), layout: layout(v, title, images), message: msg, bad: isBad};
      }
    };
  }

  // --- maps on a plane z = const (chapters 3 and 4) --------------------------------------
  function mapSpec(cfg, kind) {
    var n = cfg.n || 100;
    var stiff = kind === "stiffness";
    var controls = lengthControls(cfg, false).concat([
      {name: "z", label: "plane z", unit: "cm", min: 10, max: 130, step: 0.5, value: cfg.z}
    ]);
    if (stiff) {
      controls.push({name: "k", label: "k", unit: "(force unit)/rad", min: 0.1, max: 10, step: 0.1, value: cfg.k || 1});
      controls.push({name: "map", label: "map", value: cfg.map || "log10kappa",
                     options: [["log10kappa", "log10 kappa_s"], ["kappa", "kappa_s"], ["eta", "eta_s"]]});
    } else {
      controls.push({name: "eps_deg", label: "eps", unit: "deg", min: 0.001, max: 1, step: 0.001, value: cfg.eps_deg, width: "10em"});
      controls.push({name: "map", label: "error", value: cfg.map || "overall",
                     options: [["overall", "overall"], ["dx", "dx"], ["dy", "dy"], ["dz", "dz"],
                               ["inv2", "1/kappa_2"], ["invF", "1/kappa_F"], ["ratio", "first-order / geometric"]]});
    }
    var labels = {log10kappa: "log10 kappa_s (cm^2/k)", kappa: "kappa_s (cm^2/k)", eta: "eta_s",
                  overall: "log10 overall error (cm)", dx: "log10 dx (cm)", dy: "log10 dy (cm)", dz: "log10 dz (cm)",
                  inv2: "1/kappa_2 (2-norm)", invF: "1/kappa_F (Frobenius, with 1/3)", ratio: "first-order / geometric overall"};
    function layout(title) {
      return {title: {text: title, font: {size: 14}}, height: 540, margin: {l: 60, r: 20, t: 60, b: 50},
              xaxis: {title: {text: "x (cm)"}}, yaxis: {title: {text: "y (cm)"}, scaleanchor: "x", scaleratio: 1}};
    }
    return {
      title: stiff ? "Stiffness explorer: kappa_s and eta_s on a plane z" : "Error explorer: the maximum errors on a plane z",
      model: (stiff ? "Jacobian stiffness model K = k (J J^T)^-1 (section 3.2), stiffness index kappa_s = 1/sigma_min, " +
                      "condition index eta_s = sigma_min/sigma_max"
                    : "Geometric model (Algorithm 1: forward kinematics at the eight corners of theta_0 +/- eps), " +
                      "its errors drawn as log10; beside it the Jacobian error model (section 4.1: the inverse condition " +
                      "numbers of J) and the first-order over the geometric overall error") +
             ", on a " + n + " x " + n + " grid over the section of W; the chapter's figures use 224 x 224 = 50,176 points.",
      height: 540,
      controls: controls,
      empty: function (v, why) {
        return {data: [{type: "heatmap", x: [], y: [], z: [], colorscale: "Viridis"}], layout: layout("nothing to draw: " + why)};
      },
      figure: function (v) {
        var bad = geometryOrMessage(v);
        if (bad) { throw new Error(bad); }
        var which = v.map, param = stiff ? v.k : v.eps_deg * Math.PI / 180;
        var m = I.planeMap(G(v), v.z, n, which, param);
        if (!m.x.length) {
          throw new Error("the plane z = " + v.z.toFixed(1) + " cm does not meet the workspace of G = (" +
                          [v.a, v.b, v.R, v.r].join(", ") + ") on the z axis");
        }
        var trace = {type: "heatmap", x: m.x, y: m.y, z: m.z, colorscale: "Viridis", zsmooth: "fast",
                     zmin: /^(eta|inv2|invF)$/.test(which) ? 0 : undefined, zmax: /^(eta|inv2|invF)$/.test(which) ? 1 : undefined,
                     colorbar: {title: {text: labels[which], side: "right"}},
                     hovertemplate: "x=%{x:.2f}<br>y=%{y:.2f}<br>" + labels[which] + "=%{z:.5g}<extra></extra>"};
        var what = stiff ? labels[which] + " (k = " + v.k.toFixed(1) + ")"
                         : labels[which] + (/^inv/.test(which) ? "" : " at eps = " + v.eps_deg.toFixed(3) + " deg");
        var title = what + " on z = " + v.z.toFixed(1) + " cm for G = (" + [v.a, v.b, v.R, v.r].join(", ") + ") cm";
        var msg = m.valid.toLocaleString("en") + " of " + (n * n).toLocaleString("en") + " points have a value " +
                  "(blank: outside W, singular" + (stiff ? "" : ", or a corner that cannot assemble") + ")";
        return {data: [trace], layout: layout(title), message: msg, timed: true};
      }
    };
  }

  // --- Level 2: the error curves and eps_d (chapter 5) ----------------------------------
  function level2Spec(cfg) {
    var grid = cfg.grid || [20, 20, 10], thesis = cfg.thesis_grid || [80, 80, 40], interval = cfg.eps_deg || [0.001, 0.5];
    var samples = cfg.samples || 21, memo = {key: null, prep: null, curves: null};
    var eps = [];
    for (var i = 0; i < samples; i++) { eps.push(interval[0] + i * (interval[1] - interval[0]) / (samples - 1)); }
    function layout(title, epsd) {
      var lay = {title: {text: title, font: {size: 14}}, height: 460, margin: {l: 60, r: 20, t: 60, b: 50},
                 xaxis: {title: {text: "actuator error eps (deg)"}, range: [0, interval[1]]},
                 yaxis: {title: {text: "f_i(eps) = largest error - target (cm)"}},
                 shapes: [{type: "line", xref: "paper", x0: 0, x1: 1, y0: 0, y1: 0, line: {color: "grey", width: 1}}]};
      if (epsd !== null && epsd !== undefined) {
        lay.shapes.push({type: "line", yref: "paper", x0: epsd, x1: epsd, y0: 0, y1: 1, line: {color: "crimson", dash: "dash"}});
        lay.annotations = [{x: epsd, yref: "paper", y: 1, text: "eps_d = " + epsd.toFixed(4) + " deg", showarrow: false,
                            xanchor: "left", yanchor: "bottom", font: {color: "crimson"}}];
      }
      return lay;
    }
    return {
      title: "Level 2 explorer: the error curves f_i(eps) and eps_d",
      model: "Geometric model, " + grid.join(" x ") + " grid of W_P (the box about home); the chapter's figure uses the " +
             "thesis's " + thesis.join(" x ") + ". eps_d by Brent's method (as deltalib level2) on [" + interval.join(", ") +
             "] deg; the curves sample " + samples + " values of eps. The geometry sliders move in 0.01 cm steps, so they " +
             "start from (" + [cfg.a, cfg.b, cfg.R, cfg.r].join(", ") + ") cm rounded to them.",
      height: 460,
      controls: [
        {name: "a", label: "a", unit: "cm", min: 5, max: 45, step: 0.01, value: cfg.a},
        {name: "b", label: "b", unit: "cm", min: 55, max: 95, step: 0.01, value: cfg.b},
        {name: "R", label: "R", unit: "cm", min: 10, max: 20, step: 0.01, value: cfg.R},
        {name: "r", label: "r", unit: "cm", min: 5, max: 10, step: 0.01, value: cfg.r},
        {name: "LX", label: "box LX", unit: "cm", min: 2, max: 60, step: 1, value: cfg.box[0]},
        {name: "LY", label: "LY", unit: "cm", min: 2, max: 60, step: 1, value: cfg.box[1]},
        {name: "LZ", label: "LZ", unit: "cm", min: 2, max: 60, step: 1, value: cfg.box[2]},
        {name: "dx", label: "target dx", unit: "cm", min: 0.01, max: 0.5, step: 0.005, value: cfg.targets[0]},
        {name: "dy", label: "dy", unit: "cm", min: 0.01, max: 0.5, step: 0.005, value: cfg.targets[1]},
        {name: "dz", label: "dz", unit: "cm", min: 0.01, max: 0.5, step: 0.005, value: cfg.targets[2]}
      ],
      empty: function (v, why) {
        return {data: [0, 1, 2].map(function (i) { return {type: "scatter", x: [], y: [], mode: "lines", name: "f_" + (i + 1)}; })
                  .concat([{type: "scatter", x: [], y: [], mode: "markers", name: "roots"}]),
                layout: layout("nothing to draw: " + why, null)};
      },
      figure: function (v) {
        var bad = geometryOrMessage(v);
        if (bad) { throw new Error(bad); }
        var box = [v.LX, v.LY, v.LZ], key = gKey(v) + "|" + box.join(",");
        if (memo.key !== key) {
          memo.key = null;
          memo.prep = I.level2Prepare(G(v), box, {grid: grid});
          memo.curves = eps.map(function (e) { return memo.prep.errorsAt(e * Math.PI / 180); });
          memo.key = key;
        }
        var targets = [v.dx, v.dy, v.dz], names = ["f_1 (x)", "f_2 (y)", "f_3 (z)"];
        var traces = names.map(function (nm, i) {
          return {type: "scatter", x: eps, y: memo.curves.map(function (c) { return c[i] - targets[i]; }), mode: "lines", name: nm};
        });
        var res = null, msg, isBad = false;
        try {
          res = I.level2Solve(memo.prep, targets, interval);
          msg = "eps_d = " + res.eps_d_deg.toFixed(5) + " deg (set by the " + res.axis + " axis); roots of f_x, f_y, f_z: " +
                res.roots_deg.map(function (x) { return x === null ? "none" : x.toFixed(5); }).join(", ") + " deg" +
                (res.notes.length ? "; " + res.notes.join("; ") : "");
        } catch (e) { msg = "no eps_d: " + e.message; isBad = true; }
        var rx = res ? res.roots_deg.filter(function (x) { return x !== null; }) : [];
        traces.push({type: "scatter", x: rx, y: rx.map(function () { return 0; }), mode: "markers", name: "roots",
                     marker: {size: 9, color: "black"}});
        var title = "f_i(eps) over the " + box.join(" x ") + " cm box for G = (" + [v.a, v.b, v.R, v.r].join(", ") + ") cm";
        return {data: traces, layout: layout(title, res ? res.eps_d_deg : null), message: msg, bad: isBad, timed: true};
      }
    };
  }

  // --- manufacturing tolerances: the worst case over the tolerance box at P (chapter 8) --
  function toleranceSpec(cfg) {
    var names = ["|e_x|", "|e_y|", "|e_z|", "|e|"];
    function layout(title) {
      return {title: {text: title, font: {size: 13}}, height: 440, margin: {l: 70, r: 20, t: 85, b: 50}, barmode: "group",
              xaxis: {title: {text: "error component"}}, yaxis: {title: {text: "largest error over the tolerance box (cm)"}, rangemode: "tozero"},
              legend: {orientation: "h", x: 0, y: 1.0, yanchor: "bottom"}};
    }
    function bars(name, y, color) {
      return {type: "bar", name: name, x: y.length ? names : [], y: y, marker: {color: color},
              hovertemplate: "%{x}: %{y:.6g} cm<extra>" + name + "</extra>"};
    }
    return {
      title: "Tolerance explorer: the worst-case pose error of a built robot at P",
      model: "Built-robot model of this chapter (deltalib.tolerance): leg i built with its own a_i, b_i, R_i, r_i, its base joint " +
             "rotated by dphi_i and its actuator off by dtheta_i, driven by the nominal inverse kinematics. At the one point P (no " +
             "grid: the chapter's figures use the grid of W_P), the largest |e_x|, |e_y|, |e_z| and |e| over every vertex of the " +
             "tolerance box |da_i|, |db_i|, |dR_i|, |dr_i| <= T, |dphi_i| <= A, |dtheta_i| <= eps (2^18 = 262,144 built robots when " +
             "all three are set; deltalib.tolerance.worst_case with method \"enumerate\"), beside the first-order (linear) estimate.",
      height: 440,
      controls: lengthControls(cfg, true).concat(pointControls(cfg), [
        {name: "tol_length", label: "length tolerance T", unit: "cm", min: 0, max: 0.5, step: 0.001, value: cfg.tol_length, width: "10em"},
        {name: "tol_angle_deg", label: "joint angle tolerance A", unit: "deg", min: 0, max: 0.5, step: 0.001, value: cfg.tol_angle_deg, width: "10em"},
        {name: "eps_deg", label: "actuator error eps", unit: "deg", min: 0, max: 0.5, step: 0.001, value: cfg.eps_deg, width: "10em"}
      ]),
      empty: function (v, why) {
        return {data: [bars("worst case over the vertices", [], "#d62728"), bars("linear (first order)", [], "#1f77b4")],
                layout: layout("nothing to draw: " + why)};
      },
      figure: function (v) {
        var bad = geometryOrMessage(v);
        if (bad) { throw new Error(bad); }
        var res = D.tolerance(G(v), [v.x, v.y, v.z], v.tol_length, v.tol_angle_deg, v.eps_deg);
        var wc = res.worst_case, lin = res.linear;
        var w = [wc.dx, wc.dy, wc.dz, wc.overall], l = [lin.dx, lin.dy, lin.dz, lin.overall];
        var title = "P = (" + v.x.toFixed(2) + ", " + v.y.toFixed(2) + ", " + v.z.toFixed(2) + ") cm, G = (" +
                    [v.a, v.b, v.R, v.r].join(", ") + ") cm; T = " + v.tol_length.toFixed(3) + " cm, A = " +
                    v.tol_angle_deg.toFixed(3) + " deg, eps = " + v.eps_deg.toFixed(3) + " deg";
        var msg = wc.overall > 0
          ? "worst case over the " + res.vertices.toLocaleString("en") + " vertices of the tolerance box: |e| = " + wc.overall.toPrecision(5) +
            " cm, |e_x| = " + wc.dx.toPrecision(5) + " cm; the linear estimate of |e| is " +
            Math.abs(100 * (lin.overall / wc.overall - 1)).toPrecision(2) + " % " + (lin.overall <= wc.overall ? "below" : "above") + " it"
          : "every tolerance is zero: the built robot is the nominal one and goes to P";
        return {data: [bars("worst case over the vertices", w, "#d62728"), bars("linear (first order)", l, "#1f77b4")],
                layout: layout(title), message: msg, timed: true};
      }
    };
  }

  // --- a pasted Klipper configuration: its workspace and accuracy (chapter 11) -----------
  // The configuration is read by the port (deltalib.js klipperConfig, held to deltalib's
  // import); the map is over a plane z = const of Klipper's frame (mm above the bed): the
  // log10 of the geometric model's overall error at K steps of the configuration's step
  // angle, or where the machine reaches (1) and where it is usable (2: both singularity
  // measures at least chapter 6's margins, 0.1 and 0.3, and the working and assembly modes
  // of home).  Klipper's own boundary at that height (max_xy, tapered above limit_z) is
  // drawn over it.
  var KLIPPER_EXAMPLES = {
    example: "# Klipper's config/example-rotary-delta.cfg (its kinematics)\n[printer]\nkinematics: rotary_delta\n" +
             "shoulder_radius: 33.900\nshoulder_height: 412.900\n\n[stepper_a]\nstep_distance: 0.001963495\n" +
             "position_endstop: 252\nupper_arm_length: 170.000\nlower_arm_length: 320.000\n\n[stepper_b]\n" +
             "step_distance: 0.001963495\n\n[stepper_c]\nstep_distance: 0.001963495\n",
    geared: "# a geared rotary delta, stepper b off its angle and with a longer arm\n[printer]\nkinematics: rotary_delta\n" +
            "shoulder_radius: 40\nshoulder_height: 330\n\n[stepper_a]\nmicrosteps: 16\ngear_ratio: 60:20\n" +
            "position_endstop: 170\nupper_arm_length: 130\nlower_arm_length: 280\n\n[stepper_b]\nmicrosteps: 16\n" +
            "gear_ratio: 60:20\nangle: 151.5\nupper_arm_length: 132\n\n[stepper_c]\nmicrosteps: 16\ngear_ratio: 60:20\n"
  };
  function firmwareSpec(cfg) {
    var n = cfg.n || 61, memo = {text: null, machine: null, error: null, example: null};
    var start = cfg.config || KLIPPER_EXAMPLES[cfg.example || "example"];
    function layout(title, ext) {
      return {title: {text: title, font: {size: 13}}, height: 560, margin: {l: 60, r: 20, t: 60, b: 50},
              showlegend: true, legend: {orientation: "h", x: 0, y: -0.12},
              xaxis: {title: {text: "x (mm, Klipper's frame)"}, range: ext ? [-ext, ext] : undefined},
              yaxis: {title: {text: "y (mm)"}, scaleanchor: "x", scaleratio: 1, range: ext ? [-ext, ext] : undefined}};
    }
    function machine(text) {
      if (memo.text !== text) {
        memo.text = text; memo.machine = null; memo.error = null;
        try {
          var m = I.klipperParse(text);
          memo.machine = {m: m, limits: I.klipperLimits(m), json: D.klipperConfig(text)};
        } catch (e) { memo.error = e.message; }
      }
      if (memo.error) { throw new Error(memo.error); }
      return memo.machine;
    }
    return {
      title: "Your machine: paste a Klipper rotary_delta configuration",
      model: "Klipper's rotary_delta read as deltalib import reads it (the port, held to deltalib on the book's test " +
             "cases); on an " + n + " x " + n + " grid of the plane z (mm above the bed): the geometric model's overall error " +
             "(Algorithm 1) at K steps of the configuration's step angle, or the reachable and the usable region (margins " +
             "0.1 and 0.3 of chapter 6); Klipper's own boundary (max_xy, tapered above limit_z) in red.",
      height: 560,
      controls: [
        {name: "config", label: "printer.cfg ([printer] and [stepper_a|b|c]; other sections are ignored)", text: true,
         value: start, rows: 12},
        {name: "example", label: "start from", value: cfg.example || "example",
         options: [["example", "Klipper's example"], ["geared", "a geared machine, stepper b off"]]},
        {name: "z", label: "plane z", unit: "mm", min: -100, max: 450, step: 1, value: cfg.z === undefined ? 60 : cfg.z},
        {name: "steps", label: "error K", unit: "steps", min: 0.5, max: 10, step: 0.5, value: cfg.steps || 1},
        {name: "map", label: "map", value: cfg.map || "error",
         options: [["error", "accuracy (log10 error)"], ["usable", "reachable / usable"]]}
      ],
      empty: function (v, why) {
        return {data: [{type: "heatmap", x: [], y: [], z: [], colorscale: "Viridis", name: "map"},
                       {type: "scatter", mode: "lines", x: [], y: [], name: "Klipper's limit"}],
                layout: layout("nothing to draw: " + why)};
      },
      figure: function (v, ex) {
        if (v.example !== memo.example) {          // an example chosen: its text in the box
          if (memo.example !== null) { ex.setValue("config", KLIPPER_EXAMPLES[v.example]); v.config = KLIPPER_EXAMPLES[v.example]; }
          memo.example = v.example;
        }
        var mm = machine(v.config), m = mm.m, lim = mm.limits, js = mm.json;
        var step = js.machine.step_deg, eps = v.steps * step * Math.PI / 180;
        var reach = Math.max.apply(null, m.legs.map(function (l) { return l.R + l.a + l.b; }));
        var hw = Math.max(1.25 * lim.max_xy, 0.6 * reach);
        var map = I.machineMap(m, v.z, n, v.map === "usable" ? "usable" : "error", eps, hw);
        var rmax = v.z > lim.limit_z ? Math.min(lim.max_xy, lim.max_z - v.z) : lim.max_xy;
        var allowed = v.z >= lim.min_z && v.z <= lim.max_z && rmax > 0;
        var circ = {x: [], y: []};
        if (allowed) {
          for (var k = 0; k <= 120; k++) { var t = 2 * Math.PI * k / 120; circ.x.push(rmax * Math.cos(t)); circ.y.push(rmax * Math.sin(t)); }
        }
        var trace = v.map === "usable"
          ? {type: "heatmap", x: map.x, y: map.y, z: map.z, zmin: 1, zmax: 2, name: "map", showscale: false,
             colorscale: [[0, "#c6dbef"], [0.5, "#c6dbef"], [0.5, "#2171b5"], [1, "#2171b5"]],
             hovertemplate: "x=%{x:.1f}<br>y=%{y:.1f}<br>%{z}: 1 reachable, 2 usable<extra></extra>"}
          : {type: "heatmap", x: map.x, y: map.y, z: map.z, colorscale: "Viridis", zsmooth: "fast", name: "map",
             colorbar: {title: {text: "log10 error (mm)", side: "right"}},
             hovertemplate: "x=%{x:.1f}<br>y=%{y:.1f}<br>log10 error=%{z:.3f}<extra></extra>"};
        var edge = {type: "scatter", mode: "lines", x: circ.x, y: circ.y, name: "Klipper's limit at this z",
                    line: {color: "crimson", width: 2, dash: "dot"}, hoverinfo: "skip"};
        // the numbers inside Klipper's limit at this height
        var inside = 0, vals = [], usable = 0, reachable = 0;
        for (var iy = 0; iy < n; iy++) {
          for (var ix = 0; ix < n; ix++) {
            var val = map.z[iy][ix];
            if (val !== null) { reachable++; if (val === 2) { usable++; } }
            if (allowed && map.x[ix] * map.x[ix] + map.y[iy] * map.y[iy] <= rmax * rmax) {
              inside++;
              if (val !== null && v.map !== "usable") { vals.push(Math.pow(10, val)); }
            }
          }
        }
        var msg = "Klipper: max_xy " + lim.max_xy.toFixed(1) + " mm, z " + lim.min_z.toFixed(0) + " to " + lim.max_z.toFixed(1) +
                  " mm (tapered above " + lim.limit_z.toFixed(1) + "); one step " + step.toPrecision(4) + " deg; ";
        if (v.map === "usable") {
          msg += map.valid.toLocaleString("en") + " of " + (n * n).toLocaleString("en") + " points reachable, " + usable.toLocaleString("en") +
                 " usable at z = " + v.z.toFixed(0) + " mm";
        } else if (vals.length) {
          vals.sort(function (p, q) { return p - q; });
          msg += "inside Klipper's limit the error at " + v.steps + " step(s) is " + vals[Math.floor(vals.length / 2)].toPrecision(3) +
                 " mm (median), up to " + vals[vals.length - 1].toPrecision(3) + " mm";
        } else {
          msg += "Klipper allows no move at z = " + v.z.toFixed(0) + " mm";
        }
        var title = (v.map === "usable" ? "Reachable and usable" : "Overall error at " + v.steps + " step(s)") +
                    " on z = " + v.z.toFixed(0) + " mm above the bed (Klipper's frame)";
        return {data: [trace, edge], layout: layout(title, hw), message: msg, timed: true};
      }
    };
  }

  var SPECS = {firmware: firmwareSpec, kinematics: kinematicsSpec, stiffness: function (c) { return mapSpec(c, "stiffness"); },
               error: function (c) { return mapSpec(c, "error"); }, level2: level2Spec, tolerance: toleranceSpec};
  var DEFAULTS = {
    kinematics: {a: 30, b: 70, R: 20, r: 10, x: 12, y: -8, z: 63.4},
    stiffness: {a: 30, b: 70, R: 20, r: 10, z: 67, k: 1, n: 100},
    error: {a: 30, b: 70, R: 20, r: 10, z: 67, eps_deg: 0.062, n: 100},
    level2: {a: 39.9863, b: 79.9235, R: 10.0166, r: 9.9834, box: [40, 40, 30], targets: [0.175, 0.175, 0.2], grid: [20, 20, 10]},
    tolerance: {a: 39.99, b: 79.92, R: 10.02, r: 9.98, x: 5, y: -5, z: 75, tol_length: 0.01, tol_angle_deg: 0.01, eps_deg: 0.02},
    firmware: {example: "example", z: 60, steps: 1, map: "error", n: 61}
  };

  function mount(elm, options) {
    if (elm.__deltalibExplorer) { return elm.__deltalibExplorer; }
    var kind = elm.getAttribute("data-explorer");
    if (!SPECS[kind]) { throw new Error("unknown explorer " + JSON.stringify(kind)); }
    var cfg = {}, given = {};
    try { given = JSON.parse(elm.getAttribute("data-config") || "{}"); } catch (e) { given = {}; }
    Object.keys(DEFAULTS[kind]).forEach(function (k) { cfg[k] = DEFAULTS[kind][k]; });
    Object.keys(given).forEach(function (k) { cfg[k] = given[k]; });
    var ex = new Explorer(elm, SPECS[kind](cfg), options);
    elm.__deltalibExplorer = ex;
    return ex;
  }
  function mountAll() {
    var all = document.querySelectorAll(".deltalib-explorer[data-explorer]");
    return Array.prototype.map.call(all, function (e) { return mount(e); });
  }
  root.deltalibExplorers = {mount: mount, mountAll: mountAll, specs: SPECS, defaults: DEFAULTS};
})(window);

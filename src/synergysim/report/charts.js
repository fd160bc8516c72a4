/* synergysim report: the figures drawn in the page from its figure data (uPlot).
 * Every <div class="chart" data-chart="KIND" data-key="KEY"> is drawn from the JSON document
 * #synergysim-figure-data when it is first visible (a closed <details> when it opens). Each chart
 * made is kept in window.synergysimCharts["KIND:KEY[:PANEL]"] (its uPlot instance: .data holds
 * the numbers drawn), so the page can be checked against its tables. Drag to zoom a chart
 * (a recording's three panels zoom together), double-click to zoom out; the legend shows the
 * values under the cursor. */
(function () {
  "use strict";
  var DATA = JSON.parse(document.getElementById("synergysim-figure-data").textContent);
  var LABELS = DATA.labels || {};
  var COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf"];
  var charts = window.synergysimCharts = {};
  window.synergysimFigureData = DATA;

  function colour(i) { return COLOURS[i % COLOURS.length]; }
  function decode(text, Type) {
    var bytes = atob(text), buffer = new ArrayBuffer(bytes.length), view = new Uint8Array(buffer);
    for (var i = 0; i < bytes.length; i++) view[i] = bytes.charCodeAt(i);
    return new Type(buffer);
  }
  function width(el) { return Math.max(320, Math.min(1080, (el.parentNode.clientWidth || 900) - 10)); }
  function fmt(v, digits) { return v == null ? "–" : (+v).toPrecision(digits || 3); }
  function range(values, pad) {
    var lo = Infinity, hi = -Infinity;
    values.forEach(function (v) { if (v != null && isFinite(v)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } });
    if (!isFinite(lo)) return [0, 1];
    var p = (hi - lo || Math.abs(hi) || 1) * (pad || 0.05);
    return [lo - p, hi + p];
  }
  function title(el, text) {
    var h = document.createElement("div");
    h.className = "chart-title";
    h.textContent = text;
    el.appendChild(h);
  }
  function make(el, key, opts, data) {
    var box = document.createElement("div");
    el.appendChild(box);
    var u = new uPlot(opts, data, box);
    charts[key] = u;
    return u;
  }
  // shaded spans [start, end] (seconds) on a chart, under its series
  function spansHook(starts, ends, fill) {
    return function (u) {
      var ctx = u.ctx, top = u.bbox.top, h = u.bbox.height;
      ctx.save();
      ctx.fillStyle = fill;
      ctx.beginPath();
      ctx.rect(u.bbox.left, top, u.bbox.width, h);
      ctx.clip();
      for (var i = 0; i < starts.length; i++) {
        var a = u.valToPos(starts[i], "x", true), b = u.valToPos(ends[i], "x", true);
        ctx.fillRect(a, top, b - a, h);
      }
      ctx.restore();
    };
  }
  function vline(x, stroke, dash) {
    return function (u) {
      if (x == null) return;
      var ctx = u.ctx, px = u.valToPos(x, "x", true);
      ctx.save();
      ctx.strokeStyle = stroke;
      ctx.setLineDash(dash || []);
      ctx.lineWidth = 1.5 * devicePixelRatio;
      ctx.beginPath();
      ctx.moveTo(px, u.bbox.top);
      ctx.lineTo(px, u.bbox.top + u.bbox.height);
      ctx.stroke();
      ctx.restore();
    };
  }
  function hline(y, stroke, dash) {
    return function (u) {
      if (y == null) return;
      var ctx = u.ctx, py = u.valToPos(y, "y", true);
      ctx.save();
      ctx.strokeStyle = stroke;
      ctx.setLineDash(dash || []);
      ctx.lineWidth = devicePixelRatio;
      ctx.beginPath();
      ctx.moveTo(u.bbox.left, py);
      ctx.lineTo(u.bbox.left + u.bbox.width, py);
      ctx.stroke();
      ctx.restore();
    };
  }
  // tick labels for small values (the activity curve, V²/Hz; the spectrum, V) in exponent form
  function ticks(u, values) {
    return values.map(function (v) { return v === 0 ? "0" : Math.abs(v) < 1e-2 || Math.abs(v) >= 1e5 ? v.toExponential(1) : String(+v.toPrecision(4)); });
  }
  function bars(size) {
    return uPlot.paths.bars({size: [size || 0.8, 60]});
  }
  function points(stroke, size) {
    return {stroke: stroke, fill: stroke, paths: function () { return null; }, points: {show: true, size: size || 7, stroke: stroke, fill: stroke}};
  }

  // ---- a recording's trial localisation (the paper's Fig. 5): three panels zoomed together
  function localisation(el, key) {
    var d = DATA.localisation[key];
    var t = Array.from(decode(d.t, Float32Array)), ct = Array.from(decode(d.curve_t, Float32Array));
    var curve = Array.from(decode(d.curve, Float32Array));
    var raw = decode(d.emg, Int16Array), n = t.length, emg = [];
    d.muscles.forEach(function (m, i) {
      var row = new Array(n);
      for (var j = 0; j < n; j++) row[j] = raw[i * n + j] * d.scale[i];
      emg.push(row);
    });
    var starts = d.trials.start_s, ends = d.trials.end_s, centres = d.trials.centre_s;
    var w = width(el), sync = uPlot.sync("localisation:" + key), group = [];
    var cursor = {sync: {key: sync.key}, drag: {x: true, y: false}};
    function zoomTogether(u, scale) {
      if (scale !== "x") return;
      var x = u.scales.x;
      group.forEach(function (other) {
        if (other !== u && (other.scales.x.min !== x.min || other.scales.x.max !== x.max)) other.setScale("x", {min: x.min, max: x.max});
      });
    }
    var xr = [Math.min(t[0], ct[0]), Math.max(t[n - 1], ct[ct.length - 1])];
    var xscale = {time: false, range: function (u, lo, hi) { return lo == null ? xr : [lo, hi]; }};
    // 1. the summed activity spectrogram (dB), an image placed on the time and frequency axes
    var image = null, e = d.extent;
    if (d.spectrogram) {
      image = new Image();
      image.src = "data:image/png;base64," + d.spectrogram;
    }
    title(el, "summed activity spectrogram (" + fmt(d.db_range[0], 3) + " to " + fmt(d.db_range[1], 3) + " dB)");
    var spec = make(el, "localisation:" + key + ":spectrogram", {
      width: w, height: 130, cursor: cursor, legend: {show: false},
      scales: {x: xscale, y: {auto: false, range: [0, e ? Math.min(e[3], 500) : 500]}},
      axes: [{}, {label: "Hz", size: 60}],
      series: [{}, {show: false}],
      hooks: {setScale: [zoomTogether], drawClear: [function (u) {
        if (!image || !image.complete || !e) return;
        var ctx = u.ctx, x0 = u.valToPos(e[0], "x", true), x1 = u.valToPos(e[1], "x", true);
        var y0 = u.valToPos(e[2], "y", true), y1 = u.valToPos(e[3], "y", true);
        ctx.save();
        ctx.beginPath();
        ctx.rect(u.bbox.left, u.bbox.top, u.bbox.width, u.bbox.height);
        ctx.clip();
        ctx.imageSmoothingEnabled = false;
        ctx.drawImage(image, x0, y1, x1 - x0, y0 - y1);
        ctx.restore();
      }]}
    }, [ct, ct.map(function () { return null; })]);
    if (image) image.onload = function () { spec.redraw(false, false); };
    group.push(spec);
    // 2. the activity curve with the threshold and the trials' spans
    title(el, "activity curve (SNR " + Math.round(d.snr_db) + " dB), threshold dashed, trials shaded");
    group.push(make(el, "localisation:" + key + ":curve", {
      width: w, height: 150, cursor: cursor, scales: {x: xscale},
      axes: [{}, {label: "activity", size: 70, values: ticks}],
      series: [{label: "time (s)", value: function (u, v) { return v == null ? "–" : v.toFixed(3); }},
               {label: "activity", stroke: colour(0), width: 1, value: function (u, v) { return fmt(v); }},
               {label: "threshold", stroke: "#d62728", dash: [6, 4], width: 1, value: function (u, v) { return fmt(v); }}],
      hooks: {setScale: [zoomTogether], drawClear: [spansHook(starts, ends, "rgba(255,127,14,0.15)")]}
    }, [ct, curve, ct.map(function () { return d.threshold; })]));
    // 3. the EMG envelope (mV) per muscle, the spans and the centres (crosses at 0)
    title(el, "EMG (mV) with the " + starts.length + " trials found (spans shaded, centres ×)");
    var series = [{label: "time (s)", value: function (u, v) { return v == null ? "–" : v.toFixed(3); }}];
    d.muscles.forEach(function (m, i) { series.push({label: m, stroke: colour(i), width: 0.6, value: function (u, v) { return fmt(v); }}); });
    group.push(make(el, "localisation:" + key + ":emg", {
      width: w, height: 220, cursor: cursor, scales: {x: xscale},
      axes: [{label: "time (s)"}, {label: "EMG (mV)", size: 60}],
      series: series,
      hooks: {setScale: [zoomTogether], drawClear: [spansHook(starts, ends, "rgba(255,127,14,0.15)")], draw: [function (u) {
        var ctx = u.ctx, y = u.valToPos(0, "y", true), r = 5 * devicePixelRatio;
        ctx.save();
        ctx.strokeStyle = "#000";
        ctx.lineWidth = 2 * devicePixelRatio;
        centres.forEach(function (c) {
          var x = u.valToPos(c, "x", true);
          ctx.beginPath();
          ctx.moveTo(x - r, y - r); ctx.lineTo(x + r, y + r);
          ctx.moveTo(x - r, y + r); ctx.lineTo(x + r, y - r);
          ctx.stroke();
        });
        ctx.restore();
      }]}
    }, [t].concat(emg)));
    var list = document.createElement("p");
    list.className = "note trial-values";
    list.textContent = "Trials: " + d.trials.trial.map(function (k, i) {
      return k + ": " + starts[i].toFixed(2) + "–" + ends[i].toFixed(2) + " s (centre " + centres[i].toFixed(2) + " s)";
    }).join("; ");
    el.appendChild(list);
  }

  // ---- activation of each muscle against the angle, one line per subject (mean over trials)
  function activations(el) {
    var d = DATA.activations, w = Math.min(350, width(el) / 3 - 12);
    Object.keys(d.muscles).forEach(function (muscle) {
      var m = d.muscles[muscle], panel = document.createElement("div");
      panel.className = "chart-panel";
      el.appendChild(panel);
      title(panel, muscle);
      var series = [{label: LABELS.angle || "angle (deg)"}];
      d.subjects.forEach(function (s, i) {
        series.push({label: s, stroke: colour(i), width: 1.5, spanGaps: true, points: {show: true, size: 6},
                     value: function (u, v, si, idx) { return v == null ? "–" : v.toFixed(3) + (idx == null || m.sd[si - 1][idx] == null ? "" : " ± " + m.sd[si - 1][idx].toFixed(3)); }});
      });
      make(panel, "activations:" + muscle, {
        width: w, height: 200, scales: {x: {time: false, range: range(d.angles, 0.08)}, y: {auto: false, range: [0, 1.05]}},
        axes: [{label: LABELS.angle || "angle (deg)"}, {label: "activation", size: 50}],
        series: series, legend: {live: true}
      }, [d.angles].concat(m.mean));
    });
  }

  // ---- the model's active torque per trial, per subject; measured (dots) and sub-maximal (red)
  function torques(el) {
    var d = DATA.torques, w = Math.min(540, width(el) / 2 - 12);
    d.subjects.forEach(function (s) {
      var panel = document.createElement("div");
      panel.className = "chart-panel";
      el.appendChild(panel);
      title(panel, "subject " + s.subject + ": " + (LABELS.torque || "torque (N·m)"));
      var x = s.x;
      var flagged = s.model.map(function (v, i) { return s.submaximal[i] ? v : null; });
      var series = [{label: "trial", value: function (u, v, si, i) {
        return i == null || s.angle[i] == null ? "–" : s.recording[i] + " trial " + s.trial[i] + " (" + s.angle[i] + "°)"; }},
        {label: "model, active (N·m)", stroke: colour(0), fill: "rgba(31,119,180,0.5)", paths: bars(0.7), points: {show: false},
         value: function (u, v) { return fmt(v, 4); }},
        Object.assign(points("#d62728", 9), {label: "flagged sub-maximal", value: function (u, v) { return v == null ? "no" : "yes"; }})];
      var data = [x, s.model, flagged];
      if (s.measured) {
        series.push(Object.assign(points("#000", 6), {label: "measured (N·m)", value: function (u, v) { return fmt(v, 4); }}));
        data.push(s.measured);
      }
      if (s.muscle) {
        series.push({label: "muscle torque (N·m)", show: false, value: function (u, v) { return fmt(v, 4); }});
        data.push(s.muscle);
      }
      var groups = [];  // each angle's trials; the middle of each labels the axis with the angle
      s.angle.forEach(function (a, i) { if (i === 0 || a !== s.angle[i - 1]) groups.push([i, i]); else groups[groups.length - 1][1] = i; });
      var centres = groups.map(function (g) { return (x[g[0]] + x[g[1]]) / 2; });
      var all = s.model.concat(s.measured || []).concat([0]);
      make(panel, "torques:" + s.subject, {
        width: w, height: 240, scales: {x: {time: false, range: [x[0] - 0.7, x[x.length - 1] + 0.7]}, y: {range: range(all, 0.08)}},
        axes: [{label: (LABELS.angle || "angle (deg)") + "; trials left to right",
                splits: function () { return centres; },
                values: function (u, splits) { return splits.map(function (v) { var k = centres.indexOf(v); return k < 0 ? "" : s.angle[groups[k][0]] + "°"; }); }},
               {label: "N·m", size: 50}],
        series: series
      }, data);
    });
  }

  // ---- natural vs evolved activation per muscle for a few trials (the paper's Figs. 10-11)
  function naturalVsEvolved(el) {
    var d = DATA.natural_vs_evolved, w = Math.min(350, width(el) / 3 - 12);
    d.panels.forEach(function (p) {
      var panel = document.createElement("div");
      panel.className = "chart-panel";
      el.appendChild(panel);
      title(panel, p.subject + " " + p.angle + "° trial " + p.trial + ": " + fmt(p.target_torque_nm, 3) + " vs " +
            fmt(p.evolved_torque_nm, 3) + " N·m, cos " + (p.cosine_similarity == null ? "–" : p.cosine_similarity.toFixed(2)));
      var x = p.muscles.map(function (_, i) { return i; });
      make(panel, "natural_vs_evolved:" + p.recording + ":" + p.trial, {
        width: w, height: 220, scales: {x: {time: false, range: [-0.6, x.length - 0.4]}, y: {auto: false, range: [0, 1.05]}},
        axes: [{splits: function () { return x; }, values: function (u, v) { return v.map(function (i) { return p.muscles[i] || ""; }); }},
               {label: "activation", size: 50}],
        series: [{label: "muscle", value: function (u, i) { return i == null ? "–" : p.muscles[i]; }},
                 {label: "natural (EMG)", stroke: colour(0), fill: "rgba(31,119,180,0.7)", paths: uPlot.paths.bars({size: [0.4, 40], align: -1}), points: {show: false}, value: function (u, v) { return fmt(v); }},
                 {label: "evolved", stroke: colour(1), fill: "rgba(255,127,14,0.7)", paths: uPlot.paths.bars({size: [0.4, 40], align: 1}), points: {show: false}, value: function (u, v) { return fmt(v); }}]
      }, [x, p.natural, p.evolved]);
    });
  }

  // ---- mean cosine similarity and Pearson r per subject against the angle
  function similarity(el) {
    var d = DATA.similarity, w = Math.min(520, width(el) / 2 - 12);
    [["cosine_mean", "cosine similarity (mean over trials)"], ["pearson_mean", "Pearson r (mean over trials)"]].forEach(function (c) {
      var panel = document.createElement("div");
      panel.className = "chart-panel";
      el.appendChild(panel);
      title(panel, c[1]);
      var series = [{label: LABELS.angle || "angle (deg)"}];
      d.subjects.forEach(function (s, i) { series.push({label: s, stroke: colour(i), width: 1, spanGaps: true, points: {show: true, size: 7}, value: function (u, v) { return fmt(v); }}); });
      make(panel, "similarity:" + c[0], {
        width: w, height: 220, scales: {x: {time: false, range: range(d.angles, 0.08)}, y: {auto: false, range: [-1.05, 1.05]}},
        axes: [{label: LABELS.angle || "angle (deg)"}, {label: c[1].split(" (")[0], size: 50}], series: series
      }, [d.angles].concat(d[c[0]]));
    });
  }

  // ---- Pearson r of each muscle's activation with the angle, per subject and pooled (Fig. 8)
  function correlations(el) {
    var d = DATA.correlations, x = d.muscles.map(function (_, i) { return i; }), k = d.subjects.length;
    var size = 0.8 / Math.max(1, k), series = [{label: "muscle", value: function (u, i) { return i == null ? "–" : d.muscles[i]; }}];
    var data = [x];
    d.subjects.forEach(function (s, i) {
      var stroke = s === "pooled" ? "#333" : colour(i), shift = (i - (k - 1) / 2) * size;
      series.push({label: s, stroke: stroke, fill: stroke, value: function (u, v, si, idx) { return idx == null || d.r[si - 1][idx] == null ? "–" : d.r[si - 1][idx].toFixed(2); },
                   paths: function (u, si, i0, i1) {  // bars shifted by the subject's place in the group
                     var ctx = new Path2D(), r = d.r[si - 1], bw = u.bbox.width / (x.length + 0.2) * size;
                     for (var j = 0; j < x.length; j++) {
                       if (r[j] == null) continue;
                       var cx = u.valToPos(x[j] + shift, "x", true), y0 = u.valToPos(0, "y", true), y1 = u.valToPos(r[j], "y", true);
                       ctx.rect(cx - bw / 2, Math.min(y0, y1), bw, Math.abs(y1 - y0));
                     }
                     return {stroke: ctx, fill: ctx};
                   }, points: {show: false}});
      data.push(d.r[i]);
    });
    make(el, "correlations", {
      width: Math.min(800, width(el)), height: 260, scales: {x: {time: false, range: [-0.6, x.length - 0.4]}, y: {auto: false, range: [-1, 1]}},
      axes: [{splits: function () { return x; }, values: function (u, v) { return v.map(function (i) { return d.muscles[i] || ""; }); }},
             {label: "Pearson r with " + (LABELS.joint || "joint") + " angle", size: 60}],
      series: series, hooks: {draw: [hline(0, "#000")]}
    }, data);
  }

  // ---- the averaged spectrum and the cut-off (the paper's Fig. 6)
  function spectrum(el) {
    var d = DATA.spectrum;
    make(el, "spectrum", {
      width: Math.min(800, width(el)), height: 240, scales: {x: {time: false}},
      axes: [{label: "frequency (Hz)"}, {label: "mean amplitude", size: 70, values: ticks}],
      series: [{label: "frequency (Hz)", value: function (u, v) { return v == null ? "–" : v.toFixed(1); }},
               {label: "averaged spectrum", stroke: "#333", width: 1, value: function (u, v) { return fmt(v); }}],
      hooks: {draw: [vline(d.cutoff_hz, "#d62728", [6, 4]), hline(d.threshold, "#ff7f0e", [2, 3])]}
    }, [d.frequencies_hz, d.amplitude]);
    var note = document.createElement("p");
    note.className = "note";
    note.textContent = "cut-off " + (d.cutoff_hz == null ? "–" : d.cutoff_hz.toFixed(1)) + " Hz (red dashes)" + (d.threshold == null ? "" : "; the heuristic's amplitude threshold dotted");
    el.appendChild(note);
  }

  // ---- pooled synergy weights and the VAF against the number of synergies
  function synergies(el) {
    var d = DATA.synergies;
    d.weights.forEach(function (s) {
      var panel = document.createElement("div");
      panel.className = "chart-panel";
      el.appendChild(panel);
      title(panel, "pooled synergy " + s.synergy);
      var x = s.muscles.map(function (_, i) { return i; });
      make(panel, "synergies:" + s.synergy, {
        width: 260, height: 200, scales: {x: {time: false, range: [-0.6, x.length - 0.4]}, y: {range: range(s.weight.concat([0]), 0.05)}},
        axes: [{splits: function () { return x; }, values: function (u, v) { return v.map(function (i) { return s.muscles[i] || ""; }); }},
               {label: "weight (unit norm)", size: 50}],
        series: [{label: "muscle", value: function (u, i) { return i == null ? "–" : s.muscles[i]; }},
                 {label: "weight", stroke: "#2ca02c", fill: "rgba(44,160,44,0.7)", paths: bars(0.7), points: {show: false}, value: function (u, v) { return fmt(v); }}]
      }, [x, s.weight]);
    });
    if (!d.vaf.length) return;
    var panel = document.createElement("div");
    panel.className = "chart-panel";
    el.appendChild(panel);
    title(panel, "VAF (chosen number of each scope in its legend)");
    var series = [{label: "number of synergies"}], lowest = d.threshold == null ? 1 : d.threshold;
    d.vaf.forEach(function (v) { v.vaf.forEach(function (y) { if (y != null) lowest = Math.min(lowest, y); }); });
    lowest = Math.max(0, Math.floor((lowest - 0.03) * 20) / 20);  // as the PNG's VAF panel
    d.vaf.forEach(function (v, i) {
      series.push({label: v.scope + " (chosen " + v.chosen + ")", stroke: v.scope === "pooled" ? "#000" : colour(i), width: v.scope === "pooled" ? 2 : 1,
                   points: {show: true, size: 5}, value: function (u, y) { return fmt(y, 4); }});
    });
    make(panel, "synergies:vaf", {
      width: 360, height: 220, scales: {x: {time: false, range: [0.5, d.ranks[d.ranks.length - 1] + 0.5]},
                                        y: {auto: false, range: [lowest, 1.005]}},
      axes: [{label: "number of synergies", splits: function () { return d.ranks; }}, {label: "VAF", size: 50}],
      series: series, hooks: {draw: [hline(d.threshold, "#d62728", [6, 4])]}
    }, [d.ranks].concat(d.vaf.map(function (v) { return v.vaf; })));
  }

  // ---- the leg picture (the paper's Fig. 5): an SVG of the bones, each muscle's path coloured by
  // its activation (coolwarm, as the PNG), the counter torque's arrow at the joint, to scale
  function leg(el) {
    var d = DATA.leg, NS = "http://www.w3.org/2000/svg";
    var b = d.bounds, W = Math.min(760, width(el)), left = 10, top = 30, barW = 14, right = 80;
    var k = Math.min((W - left - right) / (b[2] - b[0]), 460 / (b[3] - b[1]));
    var H = top + (b[3] - b[1]) * k + 12, plotW = (b[2] - b[0]) * k;
    function X(x) { return left + (x - b[0]) * k; }
    function Y(y) { return top + (b[3] - y) * k; }
    function node(name, attrs, parent, text) {
      var n = document.createElementNS(NS, name);
      Object.keys(attrs).forEach(function (a) { n.setAttribute(a, attrs[a]); });
      if (text != null) n.textContent = text;
      (parent || svg).appendChild(n);
      return n;
    }
    function line(points) { return points.map(function (p) { return X(p[0]).toFixed(1) + "," + Y(p[1]).toFixed(1); }).join(" "); }
    var svg = document.createElementNS(NS, "svg");
    svg.setAttribute("class", "leg");
    svg.setAttribute("width", W);
    svg.setAttribute("height", H);
    svg.setAttribute("viewBox", "0 0 " + W + " " + H);
    svg.setAttribute("role", "img");
    svg.setAttribute("aria-label", d.title);
    var defs = node("defs", {});
    var marker = node("marker", {id: "synergysim-leg-arrow", viewBox: "0 0 10 10", refX: 6, refY: 5, markerWidth: 5, markerHeight: 5,
                                 orient: "auto"}, defs);
    node("path", {d: "M0,0 L10,5 L0,10 z", fill: "gold"}, marker);
    var gradient = node("linearGradient", {id: "synergysim-leg-bar", x1: 0, y1: 1, x2: 0, y2: 0}, defs);
    d.bar.forEach(function (c, i) { node("stop", {offset: (i / (d.bar.length - 1)).toFixed(3), "stop-color": c}, gradient); });
    node("text", {x: left + plotW / 2, y: 18, "text-anchor": "middle", "font-size": 13}, svg, d.title);
    if (d.bed) node("rect", {x: X(d.bed[0]), y: Y(d.bed[3]), width: (d.bed[1] - d.bed[0]) * k, height: (d.bed[3] - d.bed[2]) * k, fill: "#d9d9d9"});
    if (d.chain.length) {
      node("polyline", {points: line(d.chain), fill: "none", stroke: "#737373", "stroke-width": 7, "stroke-linecap": "round", "stroke-linejoin": "round"});
    }
    d.muscles.forEach(function (m) {
      var path = node("polyline", {points: line(m.points), fill: "none", stroke: m.colour, "stroke-width": m.label ? 3 : 1.8,
                                   "stroke-linejoin": "round", "data-muscle": m.name, "data-activation": m.activation});
      node("title", {}, path, m.name + (m.label ? " (" + m.label + ")" : "") + ": activation " + m.activation.toFixed(3));
    });
    d.chain.forEach(function (p) { node("circle", {cx: X(p[0]), cy: Y(p[1]), r: 4, fill: "#333"}); });
    d.muscles.forEach(function (m) {
      if (!m.label) return;
      node("text", {x: X(m.anchor[0]) + m.normal[0] * m.offset * 1.33, y: Y(m.anchor[1]) - m.normal[1] * m.offset * 1.33,
                    "text-anchor": "middle", "dominant-baseline": "central", "font-size": 12, "font-weight": "bold",
                    fill: m.colour, "data-label": m.label}, svg, m.label);
    });
    var centre = d.joints.knee;
    if (d.counter_torque_nm != null && centre) {
      var R = 0.07 * k, cx = X(centre[0]), cy = Y(centre[1]);
      function at(deg) { var r = deg * Math.PI / 180; return (cx + R * Math.cos(r)).toFixed(1) + "," + (cy - R * Math.sin(r)).toFixed(1); }
      // positive flexes: the arrow from 200 deg to 340 deg under the joint (counter-clockwise in the
      // leg's frame, clockwise-flag 0 on the page's y-down one), as the PNG
      var forward = d.counter_torque_nm >= 0;
      node("path", {d: "M" + at(forward ? 200 : 340) + " A" + R.toFixed(1) + "," + R.toFixed(1) + " 0 0 " + (forward ? 0 : 1) + " " + at(forward ? 340 : 200),
                    fill: "none", stroke: "gold", "stroke-width": 3, "marker-end": "url(#synergysim-leg-arrow)", "class": "counter-torque"});
      node("text", {x: left + plotW - 4, y: top + 14, "text-anchor": "end", "font-size": 12, fill: "darkgoldenrod"}, svg,
           "counter torque at the " + d.joint + " (yellow arrow): " + d.counter_torque_nm.toFixed(1) + " N·m");
    }
    var barX = left + plotW + 18, barH = Math.max(60, (H - top - 12) * 0.8), barTop = top + (H - top - 12 - barH) / 2;
    node("rect", {x: barX, y: barTop, width: barW, height: barH, fill: "url(#synergysim-leg-bar)", stroke: "#999", "stroke-width": 0.5});
    [0, 0.5, 1].forEach(function (v) {
      node("text", {x: barX + barW + 4, y: barTop + barH * (1 - v), "dominant-baseline": "central", "font-size": 11}, svg, String(v));
    });
    node("text", {x: barX + barW + 30, y: barTop + barH / 2, "text-anchor": "middle", "font-size": 11,
                  transform: "rotate(-90 " + (barX + barW + 30) + " " + (barTop + barH / 2) + ")"}, svg, "activation");
    el.appendChild(svg);
    var note = document.createElement("p");
    note.className = "note";
    note.textContent = "To scale (10 cm = " + (0.1 * k).toFixed(0) + " px), in the model's ground frame; hover a muscle for its activation.";
    el.appendChild(note);
  }

  var DRAW = {leg: leg, localisation: localisation, activations: activations, torques: torques, natural_vs_evolved: naturalVsEvolved,
              similarity: similarity, correlations: correlations, spectrum: spectrum, synergies: synergies};

  function draw(el) {
    if (el.dataset.drawn) return;
    el.dataset.drawn = "1";
    DRAW[el.dataset.chart](el, el.dataset.key);
  }
  function drawVisible() {
    document.querySelectorAll("div.chart").forEach(function (el) {
      var closed = el.closest("details:not([open])");
      if (!closed) draw(el);
    });
  }
  document.querySelectorAll("details").forEach(function (d) { d.addEventListener("toggle", drawVisible); });
  drawVisible();
})();

// Plots and tables of one pipeline run, drawn as inline SVG from the run summary JSON
// (detta_studio/report/summary.py). Used by the studio's run view and inlined whole into `detta report` pages,
// so it imports nothing and touches nothing outside the element it is given.

export const COLOURS = { raw: "#1f6fd1", filtered: "#8e44ad", truth: "#1e9e4a" };
const PALETTE = ["#1f6fd1", "#e0772b", "#1e9e4a", "#c0392b", "#8e44ad", "#7f5539", "#d6336c", "#5c677d"];

function escape(text) {
  return String(text).replace(/[&<>"']/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;" })[c]);
}

function format(value, digits = 1) {
  if (value === null || value === undefined) return "–";
  if (typeof value === "number") return Number.isInteger(value) ? String(value) : value.toFixed(digits);
  return escape(value);
}

function niceTicks(low, high, count = 5) {
  if (!(high > low)) { high = low + 1; }
  const raw = (high - low) / count;
  const magnitude = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 2.5, 5, 10].map((m) => m * magnitude).find((s) => s >= raw);
  const ticks = [];
  for (let t = Math.ceil(low / step) * step; t <= high + 1e-9; t += step) ticks.push(Number(t.toFixed(10)));
  return ticks;
}

// The legend as a row of swatches above the plot area (never over the data).
function legend(entries, x, y) {
  let offset = 0;
  return entries.map(({ name, colour, dashed }) => {
    const item = `<g class="legend-item" transform="translate(${x + offset},${y})">` +
      `<line x1="0" y1="0" x2="18" y2="0" stroke="${colour}" stroke-width="3"${dashed ? ' stroke-dasharray="4 3"' : ""}/>` +
      `<text x="22" y="4">${escape(name)}</text></g>`;
    offset += 30 + 7 * String(name).length;
    return item;
  }).join("");
}

function frame({ width, height, margin, xTicks, yTicks, xScale, yScale, xLabel, yLabel, title }) {
  const parts = [`<text class="plot-title" x="${margin.left}" y="14">${escape(title)}</text>`];
  for (const t of yTicks) {
    const y = yScale(t);
    parts.push(`<line class="grid" x1="${margin.left}" x2="${width - margin.right}" y1="${y}" y2="${y}"/>`,
      `<text class="tick" x="${margin.left - 6}" y="${y + 4}" text-anchor="end">${format(t, 1)}</text>`);
  }
  for (const t of xTicks) {
    const x = xScale(t);
    parts.push(`<text class="tick" x="${x}" y="${height - margin.bottom + 16}" text-anchor="middle">${format(t, 1)}</text>`);
  }
  parts.push(`<line class="axis" x1="${margin.left}" x2="${width - margin.right}" y1="${height - margin.bottom}" y2="${height - margin.bottom}"/>`,
    `<line class="axis" x1="${margin.left}" x2="${margin.left}" y1="${margin.top}" y2="${height - margin.bottom}"/>`,
    `<text class="axis-label" x="${(margin.left + width - margin.right) / 2}" y="${height - 4}" text-anchor="middle">${escape(xLabel)}</text>`,
    `<text class="axis-label" transform="translate(12,${(margin.top + height - margin.bottom) / 2}) rotate(-90)" text-anchor="middle">${escape(yLabel)}</text>`);
  return parts.join("");
}

// Line plot. series: [{name, values (null = gap), colour, dashed, markers (a dot per value: observations that
// arrive only every few frames)}]; x: numbers. `wrap` (e.g. 360 for angles in
// degrees): a jump of more than wrap/2 between neighbours is the ±180° seam, drawn as a gap, not a vertical line.
export function lineChart({ title, x, series, xLabel = "frame", yLabel = "", wrap = null, yRange = null, yTicks = null, width = 460, height = 220 }) {
  const margin = { top: 40, right: 12, bottom: 36, left: 48 };
  const values = series.flatMap((s) => s.values).filter((v) => v !== null && Number.isFinite(v));
  const [low, high] = yRange || [Math.min(...values, 0), Math.max(...values, 1)];
  const xLow = Math.min(...x), xHigh = Math.max(...x, xLow + 1);
  const xScale = (v) => margin.left + (v - xLow) / (xHigh - xLow) * (width - margin.left - margin.right);
  const yScale = (v) => height - margin.bottom - (v - low) / (high - low || 1) * (height - margin.top - margin.bottom);
  const paths = series.map((s) => {
    let d = "";
    let previous = null;
    s.values.forEach((v, i) => {
      if (v === null || !Number.isFinite(v)) { previous = null; return; }
      const jump = previous !== null && wrap !== null && Math.abs(v - previous) > wrap / 2;
      d += `${previous === null || jump ? "M" : "L"}${xScale(x[i]).toFixed(1)},${yScale(v).toFixed(1)}`;
      previous = v;
    });
    const line = `<path class="series" data-series="${escape(s.name)}" d="${d}" fill="none" stroke="${s.colour}" stroke-width="1.6"${s.dashed ? ' stroke-dasharray="4 3"' : ""}/>`;
    if (!s.markers) return line;
    const dots = s.values.map((v, i) => v === null || !Number.isFinite(v) ? ""
      : `<circle cx="${xScale(x[i]).toFixed(1)}" cy="${yScale(v).toFixed(1)}" r="2.2" fill="${s.colour}"/>`).join("");
    return `<g class="markers" data-series="${escape(s.name)}">${dots}</g>` + line;
  });
  return `<svg class="plot line-plot" viewBox="0 0 ${width} ${height}" width="${width}" height="${height}" role="img">` +
    frame({ width, height, margin, xTicks: niceTicks(xLow, xHigh), yTicks: yTicks || niceTicks(low, high), xScale, yScale, xLabel, yLabel, title }) +
    legend(series.map((s) => ({ name: s.name, colour: s.colour, dashed: s.dashed })), margin.left, 30) +
    paths.join("") + "</svg>";
}

// Grouped bars: labels along x, one bar per series and label. series: {name: values}.
export function barChart({ title, labels, series, yLabel = "", width = 460, height = 230 }) {
  const margin = { top: 40, right: 12, bottom: 48, left: 52 };
  const names = Object.keys(series);
  const values = names.flatMap((n) => series[n]).filter((v) => v !== null && Number.isFinite(v));
  const high = Math.max(...values, 0) || 1;
  const yTicks = niceTicks(0, high);
  const top = Math.max(high, yTicks[yTicks.length - 1]);
  const plotWidth = width - margin.left - margin.right;
  const group = plotWidth / labels.length;
  const bar = group * 0.8 / names.length;
  const yScale = (v) => height - margin.bottom - v / top * (height - margin.top - margin.bottom);
  const parts = [`<text class="plot-title" x="${margin.left}" y="14">${escape(title)}</text>`];
  for (const t of yTicks) {
    parts.push(`<line class="grid" x1="${margin.left}" x2="${width - margin.right}" y1="${yScale(t)}" y2="${yScale(t)}"/>`,
      `<text class="tick" x="${margin.left - 6}" y="${yScale(t) + 4}" text-anchor="end">${format(t, 1)}</text>`);
  }
  labels.forEach((label, i) => {
    const x0 = margin.left + i * group + group * 0.1;
    names.forEach((name, j) => {
      const v = series[name][i];
      if (v === null || !Number.isFinite(v)) return;
      const colour = COLOURS[name] || PALETTE[j % PALETTE.length];
      parts.push(`<rect class="bar" data-series="${escape(name)}" x="${(x0 + j * bar).toFixed(1)}" y="${yScale(v).toFixed(1)}" width="${(bar - 1).toFixed(1)}" height="${(yScale(0) - yScale(v)).toFixed(1)}" fill="${colour}"><title>${escape(name)} ${escape(label)}: ${format(v, 2)}</title></rect>`);
    });
    parts.push(`<text class="tick" x="${(x0 + group * 0.4).toFixed(1)}" y="${height - margin.bottom + 16}" text-anchor="middle">${escape(label)}</text>`);
  });
  parts.push(`<line class="axis" x1="${margin.left}" x2="${width - margin.right}" y1="${yScale(0)}" y2="${yScale(0)}"/>`,
    `<text class="axis-label" transform="translate(12,${(margin.top + height - margin.bottom) / 2}) rotate(-90)" text-anchor="middle">${escape(yLabel)}</text>`);
  if (names.length > 1) parts.push(legend(names.map((n, j) => ({ name: n, colour: COLOURS[n] || PALETTE[j % PALETTE.length] })), margin.left, 30));
  return `<svg class="plot bar-plot" viewBox="0 0 ${width} ${height}" width="${width}" height="${height}" role="img">${parts.join("")}</svg>`;
}

// Histogram of counts per bin ({edges, counts: {name: counts}, unit}) as grouped bars labelled by bin start.
export function histogram({ title, edges, counts, unit }) {
  const labels = edges.slice(0, -1).map((e) => format(e, edges[1] - edges[0] < 1 ? 1 : 0));
  return barChart({ title: `${title} (bins of ${format(edges[1] - edges[0], 2)} ${unit})`, labels, series: counts, yLabel: "track-frames", width: 620 });
}

function table(headers, rows) {
  return `<table><thead><tr>${headers.map((h) => `<th>${escape(h)}</th>`).join("")}</tr></thead><tbody>` +
    rows.map((r) => `<tr>${r.map((c, i) => i === 0 ? `<th>${escape(c)}</th>` : `<td>${format(c, 1)}</td>`).join("")}</tr>`).join("") +
    "</tbody></table>";
}

function section(title, body, cls = "") {
  return `<section class="run-section ${cls}"><h3>${escape(title)}</h3>${body}</section>`;
}

function configRows(config, prefix = "") {
  return Object.entries(config || {}).flatMap(([key, value]) =>
    value && typeof value === "object" && !Array.isArray(value) ? configRows(value, `${prefix}${key}.`)
      : [[`${prefix}${key}`, typeof value === "object" ? JSON.stringify(value) : String(value)]]);
}

// The whole run view: configuration, timing, tracking scores, raw vs filtered tables, per-track curves and
// error histograms. `options.maxTracks`: most per-track plots drawn (the longest tracks first).
export function renderRun(element, summary, options = {}) {
  const maxTracks = options.maxTracks ?? 24;
  const parts = [];
  const stats = summary.stats;
  if (stats) {
    const stages = Object.entries(stats.stages);
    parts.push(section("Time per stage",
      `<p>${stats.frames} frames in ${format(stats.seconds, 2)} s: ${format(stats.hz, 1)} Hz end to end; analysis stage ${format(stats.analysis_stage_hz, 1)} Hz.</p>` +
      table(["stage", "ms/frame", "Hz", "seconds"], stages.map(([n, s]) => [n, s.ms_per_frame, s.hz, s.seconds])) +
      barChart({ title: "ms per frame", labels: stages.map(([n]) => n), series: { "ms/frame": stages.map(([, s]) => s.ms_per_frame) }, yLabel: "ms" }),
      "timing"));
    const live = stats.realtime;
    if (live) {
      const modules = Object.entries(live.scheduler ?? {});
      parts.push(section("Real time",
        `<p>target ${format(live.target_hz, 1)} Hz, achieved ${format(live.achieved_hz, 1)} Hz, budget ${format(live.budget_ms, 1)} ms; ` +
        `latency (arrival to results out) p50 ${format(live.latency_ms.p50, 1)} / p95 ${format(live.latency_ms.p95, 1)} / max ${format(live.latency_ms.max, 1)} ms; ` +
        `frames dropped: ${live.dropped_frames}, over budget: ${live.over_budget_frames}; stopped by ${escape(String(live.stopped_by))}.</p>` +
        table(["module", "effective stride", "track-frames analysed %", "phase-locked frames %"],
          modules.map(([n, m]) => [n, m.effective_stride, m.share === null ? null : 100 * m.share, m.locked_share === null ? null : 100 * m.locked_share])),
        "realtime"));
    }
  } else {
    parts.push(section("Time per stage", "<p>This results file records no timing (written before stats were stored).</p>", "timing"));
  }
  if (summary.tracking) {
    const names = Object.keys(summary.tracking);
    parts.push(section("Tracking against the ground truth", table(["", ...names], [["tracks", ...names.map((n) => summary.tracking[n])]]) +
      "<p>HOTA, MOTA, IDF1, DetA, AssA, recall, precision in % (TrackEval; match at IoU ≥ 0.5).</p>", "tracking"));
  }
  const quality = summary.quality;
  if (quality && (quality.head || quality.skeleton)) {
    let body = "<p>raw: the frames a module ran on a track; filtered: every frame, free-flight predictions included.</p>";
    if (quality.skeleton) {
      const groups = Object.keys(quality.skeleton.raw.pckh);
      body += table(["skeleton PCKh %", ...groups, "offset px"], ["raw", "filtered"].map((n) => [n, ...groups.map((g) => quality.skeleton[n].pckh[g]), quality.skeleton[n].offset_px]));
      body += barChart({ title: "PCKh per joint group (%)", labels: groups, series: { raw: groups.map((g) => quality.skeleton.raw.pckh[g]), filtered: groups.map((g) => quality.skeleton.filtered.pckh[g]) }, yLabel: "%" });
    }
    if (quality.head) {
      body += table(["head", "PCO %", "error °", "n"], ["raw", "filtered"].map((n) => [n, quality.head[n].pco, quality.head[n].mae_deg, quality.head[n].n]));
    }
    parts.push(section("Raw vs filtered", body, "quality"));
  }
  const tracks = Object.entries(summary.tracks || {}).sort((a, b) => b[1].frames.length - a[1].frames.length);
  if (tracks.length) {
    const shown = tracks.slice(0, maxTracks);
    const plots = shown.map(([id, curve]) => {
      const yaw = curve.yaw_deg;
      const hasYaw = [yaw.raw, yaw.filtered].some((v) => v.some((x) => x !== null));
      const joints = curve.joint_offset_px;
      const hasJoints = [joints.raw, joints.filtered].some((v) => v.some((x) => x !== null));
      let html = "";
      if (hasYaw) {
        html += lineChart({ title: `track ${id}: head yaw`, x: curve.frames, yLabel: "yaw °", wrap: 360, yRange: [-180, 180], yTicks: [-180, -90, 0, 90, 180],
          series: [{ name: "raw", values: yaw.raw, colour: COLOURS.raw, markers: true }, { name: "filtered", values: yaw.filtered, colour: COLOURS.filtered },
            { name: "ground truth", values: yaw.truth, colour: COLOURS.truth, dashed: true }] });
      }
      if (hasJoints) {
        html += lineChart({ title: `track ${id}: mean joint offset`, x: curve.frames, yLabel: "px",
          series: [{ name: "raw", values: joints.raw, colour: COLOURS.raw, markers: true }, { name: "filtered", values: joints.filtered, colour: COLOURS.filtered }] });
      }
      return html ? `<div class="track-plots" data-track="${escape(id)}">${html}</div>` : "";
    }).join("");
    const note = tracks.length > shown.length ? `<p>The ${shown.length} longest of ${tracks.length} tracks.</p>` : "";
    if (plots) parts.push(section("Per track", note + `<div class="track-grid">${plots}</div>`, "tracks"));
  }
  const histograms = summary.histograms || {};
  if (Object.keys(histograms).length) {
    let body = "";
    if (histograms.head_error_deg) body += histogram({ title: "head yaw error", ...histograms.head_error_deg });
    if (histograms.joint_offset_px) body += histogram({ title: "mean joint offset", ...histograms.joint_offset_px });
    parts.push(section("Error histograms", body, "histograms"));
  }
  parts.push(section("Configuration", table(["setting", "value"], configRows(summary.config)), "config"));
  element.innerHTML = parts.join("");
}

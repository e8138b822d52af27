// What is shown: the current frame (going to a frame, playing), the view (zoom, pan, image <-> screen
// coordinates), and drawing the canvas and the timeline. ``render()`` is how everything else asks for an update.

import { blockOf, ensureFrame, loadBlock, loadImage, refreshFrame } from "./cache.js";
import { drawRow, trackColor } from "./draw.js";
import { toast, updatePanel } from "./panel.js";
import { $, clamp, rowsHere, selectedRow, state } from "./state.js";

const PREFETCH = [1, 2, 3, 4, 5, 6, 7, 8, -1, -2, -3]; // frames whose images load after the current one

export const canvas = $("canvas");
export const timeline = $("timeline");
const ctx = canvas.getContext("2d");

// -- updates ---------------------------------------------------------------------------------------------------------
let renderPending = false;
// Asks for the canvas and the panel to show the state: once, at the end of the current task (however many ask;
// before the browser paints or handles the next event).
export function render() {
  if (renderPending) return;
  renderPending = true;
  queueMicrotask(renderNow);
}

// Shows the state at once (what ``render`` requests; goTo times the frame change up to here).
export function renderNow() {
  renderPending = false;
  draw();
  updatePanel();
}

let drawPending = false;
// Asks for the canvas alone to be drawn at the next animation frame (pointer moves, pans).
export function scheduleDraw() {
  if (drawPending) return;
  drawPending = true;
  requestAnimationFrame(() => {
    drawPending = false;
    draw();
  });
}

// -- coordinates ------------------------------------------------------------------------------------------------------
export function toImage(event) {
  const rect = canvas.getBoundingClientRect();
  const v = state.view;
  return [(event.clientX - rect.left - v.x) / v.scale, (event.clientY - rect.top - v.y) / v.scale];
}

export function imageToClient(x, y) {
  const rect = canvas.getBoundingClientRect();
  return [rect.left + state.view.x + x * state.view.scale, rect.top + state.view.y + y * state.view.scale];
}

export function insideImage([x, y]) {
  return x >= 0 && y >= 0 && x <= state.rec.width && y <= state.rec.height;
}

// -- frames ----------------------------------------------------------------------------------------------------------
export async function goTo(frame) {
  frame = clamp(Math.round(frame), 0, state.rec.frames - 1);
  const start = performance.now();
  const token = ++state.goToken;
  state.frame = frame;
  $("slider").value = String(frame);
  $("frame-label").textContent = `frame ${frame} / ${state.rec.frames - 1}`;
  const cached = state.frames.has(frame);
  let image;
  try {
    [image] = await Promise.all([loadImage(frame), ensureFrame(frame)]);
  } catch (error) {
    toast(String(error), "error");
    return;
  }
  if (token !== state.goToken) return;
  state.images.delete(frame);
  state.images.set(frame, image);
  state.image = image;
  renderNow();
  const elapsed = performance.now() - start;
  state.frameTimes.push(elapsed);
  if (state.frameTimes.length > 500) state.frameTimes.shift();
  $("timing").textContent = `${elapsed.toFixed(1)} ms`;
  history.replaceState(null, "", `#frame=${frame}`);
  drawTimeline();
  for (const step of PREFETCH) {
    const next = frame + step;
    if (next >= 0 && next < state.rec.frames) loadImage(next).catch(() => {});
  }
  loadBlock(blockOf(Math.min(state.rec.frames - 1, frame + 20))).catch(() => {});
  if (cached && !state.playing) refreshFrame(frame); // someone else may have edited it
}

export function togglePlay() {
  state.playing = !state.playing;
  $("play-button").textContent = state.playing ? "❚❚" : "▶";
  if (state.playing) tick();
}

async function tick() {
  if (!state.playing) return;
  if (state.frame >= state.rec.frames - 1) {
    togglePlay();
    return;
  }
  const start = performance.now();
  await goTo(state.frame + 1);
  const period = 1000 / (state.rec.fps || 25);
  setTimeout(tick, Math.max(0, period - (performance.now() - start)));
}

// -- view ------------------------------------------------------------------------------------------------------------
export function fit() {
  const width = canvas.clientWidth;
  const height = canvas.clientHeight;
  const scale = 0.98 * Math.min(width / state.rec.width, height / state.rec.height);
  state.view = { scale, x: (width - scale * state.rec.width) / 2, y: (height - scale * state.rec.height) / 2, fitted: true };
  draw();
}

export function zoom(factor, clientX, clientY) {
  const rect = canvas.getBoundingClientRect();
  const cx = clientX === undefined ? rect.width / 2 : clientX - rect.left;
  const cy = clientY === undefined ? rect.height / 2 : clientY - rect.top;
  const v = state.view;
  const scale = clamp(v.scale * factor, 0.05, 40);
  const applied = scale / v.scale;
  state.view = { scale, x: cx - (cx - v.x) * applied, y: cy - (cy - v.y) * applied, fitted: false };
  draw();
}

// -- drawing ---------------------------------------------------------------------------------------------------------
export function draw() {
  const ratio = window.devicePixelRatio || 1;
  const width = Math.round(canvas.clientWidth * ratio);
  const height = Math.round(canvas.clientHeight * ratio);
  if (canvas.width !== width || canvas.height !== height) {
    canvas.width = width;
    canvas.height = height;
  }
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.clearRect(0, 0, width, height);
  if (!state.image) return;
  const v = state.view;
  ctx.setTransform(ratio * v.scale, 0, 0, ratio * v.scale, ratio * v.x, ratio * v.y);
  ctx.imageSmoothingEnabled = v.scale < 3;
  ctx.drawImage(state.image, 0, 0);
  const px = 1 / v.scale;
  const rows = [...rowsHere().values()].sort((a, b) => (a.track_id === state.selected) - (b.track_id === state.selected));
  for (const row of rows) {
    const selected = row.track_id === state.selected;
    const labels = selected && state.mode === "skeleton" ? state.jointLabels : null;
    drawRow(ctx, row, { selected, px, edges: state.rec.skeleton_edges, sides: state.jointSides, labels });
  }
  if (state.mode === "skeleton" && state.pointer && selectedRow()) drawJointCursor(px);
}

// The cross-hair of skeleton mode, with the name of the joint to place next.
function drawJointCursor(px) {
  const [x, y] = state.pointer;
  ctx.strokeStyle = "rgba(255, 255, 255, 0.8)";
  ctx.lineWidth = px;
  ctx.beginPath();
  ctx.moveTo(x - 10 * px, y);
  ctx.lineTo(x + 10 * px, y);
  ctx.moveTo(x, y - 10 * px);
  ctx.lineTo(x, y + 10 * px);
  ctx.stroke();
  ctx.font = `${13 * px}px system-ui, sans-serif`;
  ctx.fillStyle = "rgba(0, 0, 0, 0.65)";
  const text = state.jointLabels[state.joint];
  ctx.fillRect(x + 12 * px, y + 4 * px, ctx.measureText(text).width + 8 * px, 17 * px);
  ctx.fillStyle = "#7f7";
  ctx.fillText(text, x + 16 * px, y + 17 * px);
}

export function drawTimeline() {
  const ratio = window.devicePixelRatio || 1;
  const width = Math.round(timeline.clientWidth * ratio);
  const height = Math.round(timeline.clientHeight * ratio);
  timeline.width = width;
  timeline.height = height;
  const g = timeline.getContext("2d");
  g.clearRect(0, 0, width, height);
  if (!state.rec) return;
  const xOf = (frame) => ((frame + 0.5) / state.rec.frames) * width;
  const bar = Math.max(1, width / state.rec.frames);
  for (const row of state.trackRows) {
    g.fillStyle = trackColor(row.track_id, row.keyframe ? 1 : 0.45);
    const tall = row.keyframe ? height : height * 0.5;
    g.fillRect(xOf(row.frame) - bar / 2, height - tall, bar, tall);
    if (row.head_yaw_deg !== null) {
      g.fillStyle = "#59f";
      g.fillRect(xOf(row.frame) - bar / 2, 0, bar, 3 * ratio);
    }
    if (row.joints) {
      g.fillStyle = "#5d5";
      g.fillRect(xOf(row.frame) - bar / 2, 3 * ratio, bar, 3 * ratio);
    }
  }
  g.fillStyle = "#fff";
  g.fillRect(xOf(state.frame) - ratio, 0, 2 * ratio, height);
}

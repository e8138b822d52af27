// The annotation tool's browser side: frames, boxes per track, head yaw, 8 joints, keyframes, undo/redo.
// Every edit is sent at once (PUT with the version last seen); a 409 means another tab or tool changed that person,
// and the person is reloaded. State lives in ``state``; the server is the truth.

import { Api, describeError } from "./api.js";
import {
  JOINT_LABELS, HANDLE_NAMES, arrowTip, distance, drawRow, handles, headAnchor, inside, resizeBox, trackColor, yawFromPoint,
} from "./draw.js";

const $ = (id) => document.getElementById(id);
const YAW_KEYS = { 2: 0, 3: 45, 6: 90, 9: 135, 8: 180, 7: -135, 4: -90, 1: -45 };
const BLOCK = 100; // frames of annotations fetched per request
const IMAGE_CACHE = 64; // decoded frames kept
const PREFETCH = [1, 2, 3, 4, 5, 6, 7, 8, -1, -2, -3];

function clientId() {
  let id = sessionStorage.getItem("detta-client");
  if (!id) {
    id = `tab-${Math.random().toString(36).slice(2, 10)}`;
    sessionStorage.setItem("detta-client", id);
  }
  return id;
}

const api = new Api(clientId());
const canvas = $("canvas");
const ctx = canvas.getContext("2d");
const timeline = $("timeline");
const state = {
  rec: null,
  frame: 0,
  image: null,
  frames: new Map(), // frame -> Map(track_id -> row), the rows loaded so far
  blocks: new Map(), // block number -> Promise of its rows
  images: new Map(), // frame -> ImageBitmap (oldest first)
  imageLoads: new Map(), // frame -> Promise<ImageBitmap>
  queued: new Set(), // "frame:track" with a save queued but not started
  writing: new Map(), // "frame:track" -> number of writes not finished
  selected: null, // track id
  mode: "edit", // or "skeleton"
  joint: 0, // skeleton mode: index of the joint to place next
  view: { scale: 1, x: 0, y: 0, fitted: true },
  drag: null,
  pointer: null, // last pointer position, image pixels
  playing: false,
  goToken: 0,
  tracks: [],
  nextTrackId: 0,
  trackRows: [], // rows of the selected track, for the timeline
  frameTimes: [], // ms from a frame change until it is drawn
};

// -- small helpers -------------------------------------------------------------------------------------------------
const key = (frame, track) => `${frame}:${track}`;
const round2 = (v) => Math.round(v * 100) / 100;
const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));

function toast(message, kind = "") {
  const element = document.createElement("div");
  element.className = `toast ${kind}`;
  element.textContent = message;
  $("toasts").append(element);
  setTimeout(() => element.remove(), kind ? 6000 : 3000);
}

function rowsHere() {
  return state.frames.get(state.frame) || new Map();
}

function selectedRow() {
  return state.selected === null ? null : rowsHere().get(state.selected) || null;
}

function toImage(event) {
  const rect = canvas.getBoundingClientRect();
  const v = state.view;
  return [(event.clientX - rect.left - v.x) / v.scale, (event.clientY - rect.top - v.y) / v.scale];
}

function imageToClient(x, y) {
  const rect = canvas.getBoundingClientRect();
  return [rect.left + state.view.x + x * state.view.scale, rect.top + state.view.y + y * state.view.scale];
}

function insideImage([x, y]) {
  return x >= 0 && y >= 0 && x <= state.rec.width && y <= state.rec.height;
}

// -- loading -------------------------------------------------------------------------------------------------------
function loadImage(frame) {
  if (state.images.has(frame)) return Promise.resolve(state.images.get(frame));
  if (state.imageLoads.has(frame)) return state.imageLoads.get(frame);
  const load = fetch(`/api/frames/${frame}/image?rec=${state.rec.fingerprint}`)
    .then((response) => {
      if (!response.ok) throw new Error(`frame ${frame}: HTTP ${response.status}`);
      return response.blob();
    })
    .then((blob) => createImageBitmap(blob))
    .then((bitmap) => {
      state.imageLoads.delete(frame);
      state.images.set(frame, bitmap);
      for (const [old, image] of state.images) {
        if (state.images.size <= IMAGE_CACHE) break;
        if (Math.abs(old - state.frame) > 8) {
          state.images.delete(old);
          image.close();
        }
      }
      return bitmap;
    });
  load.catch(() => state.imageLoads.delete(frame));
  state.imageLoads.set(frame, load);
  return load;
}

function storeRows(frame, rows) {
  const map = new Map();
  const old = state.frames.get(frame);
  for (const row of rows) map.set(row.track_id, row);
  if (old) {
    // Rows with writes on their way stay as they are here (the server will have them shortly).
    for (const [track, row] of old) {
      if (state.writing.get(key(frame, track))) map.set(track, row);
    }
  }
  state.frames.set(frame, map);
}

function loadBlock(block) {
  if (!state.blocks.has(block)) {
    const first = block * BLOCK;
    const last = Math.min(state.rec.frames - 1, first + BLOCK - 1);
    const load = api.get(`/api/annotations?first=${first}&last=${last}`).then((result) => {
      if (result.status !== 200) throw new Error(describeError(result));
      const byFrame = new Map();
      for (const row of result.data.annotations) {
        if (!byFrame.has(row.frame)) byFrame.set(row.frame, []);
        byFrame.get(row.frame).push(row);
      }
      for (let frame = first; frame <= last; frame += 1) {
        if (!state.frames.has(frame)) storeRows(frame, byFrame.get(frame) || []);
      }
    });
    load.catch(() => state.blocks.delete(block));
    state.blocks.set(block, load);
  }
  return state.blocks.get(block);
}

async function refreshFrame(frame) {
  const result = await api.get(`/api/frames/${frame}/annotations`);
  if (result.status !== 200) return;
  storeRows(frame, result.data.annotations);
  if (frame === state.frame) {
    draw();
    updatePanel();
  }
}

async function ensureFrame(frame) {
  if (state.frames.has(frame)) return;
  const block = Math.floor(frame / BLOCK);
  if (!state.blocks.has(block)) await loadBlock(block);
  else await state.blocks.get(block);
  if (!state.frames.has(frame)) await refreshFrame(frame);
}

// Forgets what the cache holds for ``frames`` (after a server-side action) and reloads the current frame.
function invalidate(frames) {
  for (const frame of frames) {
    if (frame !== state.frame) state.frames.delete(frame);
  }
  refreshFrame(state.frame);
  refreshTracks();
}

let tracksTimer = null;
function refreshTracks() {
  clearTimeout(tracksTimer);
  tracksTimer = setTimeout(async () => {
    const result = await api.get("/api/tracks");
    if (result.status === 200) {
      state.tracks = result.data.tracks;
      state.nextTrackId = Math.max(state.nextTrackId, result.data.next_track_id);
      if (!$("progress").classList.contains("hidden")) renderProgress();
    }
    await refreshTrackRows();
  }, 150);
}

async function refreshTrackRows() {
  if (state.selected === null) {
    state.trackRows = [];
  } else {
    const result = await api.get(`/api/tracks/${state.selected}/annotations`);
    state.trackRows = result.status === 200 ? result.data.annotations : [];
  }
  drawTimeline();
}

// -- frames --------------------------------------------------------------------------------------------------------
async function goTo(frame) {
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
  draw();
  updatePanel();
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
  const ahead = Math.floor(Math.min(state.rec.frames - 1, frame + 20) / BLOCK);
  loadBlock(ahead).catch(() => {});
  if (cached && !state.playing) refreshFrame(frame); // someone else may have edited it
}

function togglePlay() {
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

// -- view ----------------------------------------------------------------------------------------------------------
function fit() {
  const width = canvas.clientWidth;
  const height = canvas.clientHeight;
  const scale = 0.98 * Math.min(width / state.rec.width, height / state.rec.height);
  state.view = { scale, x: (width - scale * state.rec.width) / 2, y: (height - scale * state.rec.height) / 2, fitted: true };
  draw();
}

function zoom(factor, clientX, clientY) {
  const rect = canvas.getBoundingClientRect();
  const cx = clientX === undefined ? rect.width / 2 : clientX - rect.left;
  const cy = clientY === undefined ? rect.height / 2 : clientY - rect.top;
  const v = state.view;
  const scale = clamp(v.scale * factor, 0.05, 40);
  const applied = scale / v.scale;
  state.view = { scale, x: cx - (cx - v.x) * applied, y: cy - (cy - v.y) * applied, fitted: false };
  draw();
}

let drawPending = false;
function scheduleDraw() {
  if (drawPending) return;
  drawPending = true;
  requestAnimationFrame(() => {
    drawPending = false;
    draw();
  });
}

function draw() {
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
    drawRow(ctx, row, { selected, px, edges: state.rec.skeleton_edges, showLabels: selected && state.mode === "skeleton" });
  }
  if (state.mode === "skeleton" && state.pointer && selectedRow()) {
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
    const text = JOINT_LABELS[state.joint];
    ctx.fillRect(x + 12 * px, y + 4 * px, ctx.measureText(text).width + 8 * px, 17 * px);
    ctx.fillStyle = "#7f7";
    ctx.fillText(text, x + 16 * px, y + 17 * px);
  }
}

function drawTimeline() {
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

// -- writing -------------------------------------------------------------------------------------------------------
function writing(id, change) {
  const count = (state.writing.get(id) || 0) + change;
  if (count > 0) state.writing.set(id, count);
  else state.writing.delete(id);
}

function body(row) {
  return {
    box: row.box.map(round2),
    head_yaw_deg: row.head_yaw_deg ?? null,
    joints: row.joints ?? null,
    ignore: Boolean(row.ignore),
    keyframe: row.keyframe !== false,
    version: row.version ?? null,
  };
}

// Sends a row (created or changed here); a save already queued for it will send the latest content anyway.
function save(row) {
  const id = key(row.frame, row.track_id);
  if (state.queued.has(id)) return;
  state.queued.add(id);
  writing(id, +1);
  api.write(async () => {
    state.queued.delete(id);
    const result = await api.request("PUT", `/api/frames/${row.frame}/annotations/${row.track_id}`, body(row));
    if (result.status === 200) {
      row.version = result.data.version;
      row.source = result.data.source;
    } else if (result.status === 409) {
      conflict(row, result.data.current);
    } else {
      toast(`Not saved: track ${row.track_id} in frame ${row.frame}: ${describeError(result)}`, "error");
      refreshFrame(row.frame);
    }
  }).finally(() => {
    writing(id, -1);
    refreshTracks();
  });
}

function remove(row) {
  const id = key(row.frame, row.track_id);
  const rows = state.frames.get(row.frame);
  if (rows) rows.delete(row.track_id);
  draw();
  updatePanel();
  writing(id, +1);
  api.write(async () => {
    if (row.version === null || row.version === undefined) return;
    const result = await api.request("DELETE", `/api/frames/${row.frame}/annotations/${row.track_id}?version=${row.version}`);
    if (result.status === 409) conflict(row, result.data.current);
    else if (result.status !== 200) toast(`Not deleted: ${describeError(result)}`, "error");
  }).finally(() => {
    writing(id, -1);
    refreshTracks();
  });
}

// Another tab or tool changed this person first: show what the server has now.
function conflict(row, current) {
  const rows = state.frames.get(row.frame);
  if (current) {
    Object.assign(row, current);
    if (rows) rows.set(row.track_id, row);
  } else if (rows) {
    rows.delete(row.track_id);
  }
  toast(`Track ${row.track_id} in frame ${row.frame} was changed elsewhere (another tab?): reloaded it. Your edit was not saved.`, "warn");
  if (row.frame === state.frame) {
    draw();
    updatePanel();
  }
}

// A server-side action (relabel, interpolate, undo, …): queued after the pending saves.
function serverAction(method, url, payload, describe) {
  return api.write(async () => {
    const result = await api.request(method, url, payload);
    if (result.status === 200) {
      if (result.data.action) toast(describe ? describe(result.data) : result.data.label);
      else toast("Nothing to do");
      invalidate(result.data.frames || []);
    } else {
      toast(describeError(result), result.status === 409 ? "warn" : "error");
      if (result.data && result.data.frames) invalidate(result.data.frames);
    }
    return result;
  });
}

// -- editing operations --------------------------------------------------------------------------------------------
function newTrackId() {
  const used = [...rowsHere().keys()];
  const id = Math.max(state.nextTrackId, ...used.map((t) => t + 1), 0);
  state.nextTrackId = id + 1;
  return id;
}

function select(trackId) {
  if (state.selected !== trackId) {
    state.selected = trackId;
    refreshTrackRows();
  }
  draw();
  updatePanel();
}

function cycleSelection(step) {
  const rows = [...rowsHere().values()].sort((a, b) => a.box[0] - b.box[0]);
  if (!rows.length) return;
  const index = rows.findIndex((r) => r.track_id === state.selected);
  select(rows[(index + step + rows.length) % rows.length].track_id);
}

function setYaw(yaw) {
  const row = selectedRow();
  if (!row) {
    toast("Select a person first (click a box or press Tab)");
    return;
  }
  row.head_yaw_deg = yaw;
  row.keyframe = true;
  save(row);
  draw();
  updatePanel();
}

function firstUnlabelled(row) {
  if (!row.joints) return 0;
  const index = row.joints.findIndex((j) => j[2] === 0);
  return index < 0 ? 0 : index;
}

function complete(row) {
  return row.joints && row.joints.every((j) => j[2] > 0);
}

function startSkeleton(jointIndex) {
  let row = selectedRow();
  if (!row) row = [...rowsHere().values()].sort((a, b) => a.box[0] - b.box[0]).find((r) => !complete(r));
  if (!row) {
    toast("Draw a box first: joints belong to a person's box");
    return;
  }
  select(row.track_id);
  state.mode = "skeleton";
  state.joint = jointIndex ?? firstUnlabelled(row);
  updateMode();
}

function stopSkeleton() {
  state.mode = "edit";
  updateMode();
}

function placeJoint(point, visibility) {
  const row = selectedRow();
  if (!row) {
    stopSkeleton();
    return;
  }
  if (visibility > 0 && !insideImage(point)) {
    toast("That is outside the image: press N to leave the joint unlabelled");
    return;
  }
  const joints = row.joints ? row.joints.map((j) => [...j]) : JOINT_LABELS.map(() => [0, 0, 0]);
  joints[state.joint] = visibility === 0 ? [0, 0, 0] : [round2(point[0]), round2(point[1]), visibility];
  row.joints = joints.every((j) => j[2] === 0) ? null : joints;
  row.keyframe = true;
  save(row);
  state.joint += 1;
  if (state.joint >= JOINT_LABELS.length) advanceSkeleton(row);
  updateMode();
  draw();
  updatePanel();
}

// After a person's 8th joint: on to the next person of the frame (left to right) who has not got all 8.
function advanceSkeleton(done) {
  const rows = [...rowsHere().values()].sort((a, b) => a.box[0] - b.box[0]);
  const start = rows.findIndex((r) => r.track_id === done.track_id);
  const next = [...rows.slice(start + 1), ...rows.slice(0, start)].find((r) => !complete(r));
  if (next) {
    select(next.track_id);
    state.joint = firstUnlabelled(next);
    toast(`Track ${done.track_id} done; now track ${next.track_id}`);
  } else {
    stopSkeleton();
    toast("Every person in this frame has all 8 joints");
  }
}

function toggleOccluded(point) {
  const hit = jointAt(point);
  if (!hit) return false;
  const joints = hit.row.joints.map((j) => [...j]);
  joints[hit.index][2] = joints[hit.index][2] === 2 ? 1 : 2;
  hit.row.joints = joints;
  hit.row.keyframe = true;
  save(hit.row);
  draw();
  updatePanel();
  return true;
}

async function copyPrevious() {
  if (state.selected === null || state.frame === 0) return;
  if (selectedRow()) {
    toast(`Track ${state.selected} already has a box here`);
    return;
  }
  await ensureFrame(state.frame - 1);
  const previous = state.frames.get(state.frame - 1).get(state.selected);
  if (!previous) {
    toast(`Track ${state.selected} has no box in the previous frame`);
    return;
  }
  const row = { frame: state.frame, track_id: state.selected, box: [...previous.box], head_yaw_deg: previous.head_yaw_deg,
                joints: null, ignore: previous.ignore, keyframe: true, source: "manual", version: null };
  rowsHere().set(row.track_id, row);
  save(row);
  draw();
  updatePanel();
}

function toggleIgnore() {
  const row = selectedRow();
  if (!row) return;
  row.ignore = !row.ignore;
  row.keyframe = true;
  save(row);
  draw();
  updatePanel();
}

function toggleKeyframe() {
  const row = selectedRow();
  if (!row) return;
  row.keyframe = !row.keyframe;
  save(row);
  draw();
  updatePanel();
}

function interpolateSelected(method) {
  if (state.selected === null) {
    toast("Select a track first");
    return;
  }
  if (!state.rec.interpolation_methods.includes(method)) {
    toast(`Interpolation "${method}" is not available`);
    return;
  }
  serverAction("POST", `/api/tracks/${state.selected}/interpolate`, { method },
    (r) => `Filled ${r.changed} frame(s) of track ${state.selected} (${method})`);
}

async function changeId() {
  if (state.selected === null) return;
  const form = await ask(`Change the id of track ${state.selected}`, `
    <label>New id <input name="id" type="number" min="0" step="1" value="${newTrackIdPreview()}" required></label>
    <label><input type="radio" name="scope" value="frame" checked> this frame only</label>
    <label><input type="radio" name="scope" value="after"> from this frame on (split)</label>
    <label><input type="radio" name="scope" value="all"> the whole track (merge, if the id is taken elsewhere)</label>`);
  if (!form) return;
  const target = Number(form.get("id"));
  const scope = form.get("scope");
  const range = scope === "frame" ? { first: state.frame, last: state.frame } : scope === "after" ? { first: state.frame } : {};
  relabel(state.selected, target, range);
}

async function mergeInto() {
  if (state.selected === null) return;
  const other = [...rowsHere().keys()].find((t) => t !== state.selected);
  const form = await ask(`Merge track ${state.selected} into…`, `
    <label>Track id <input name="id" type="number" min="0" step="1" value="${other ?? ""}" required></label>
    <p>All boxes of track ${state.selected} move to that track (refused where both have a box in one frame).</p>`);
  if (form) relabel(state.selected, Number(form.get("id")), {});
}

function split() {
  if (state.selected === null) return;
  relabel(state.selected, newTrackId(), { first: state.frame });
}

async function relabel(from, to, range) {
  if (!Number.isInteger(to) || to < 0) {
    toast("A track id is a whole number >= 0", "error");
    return;
  }
  const result = await serverAction("POST", `/api/tracks/${from}/relabel`, { to_track_id: to, ...range },
    (r) => `Track ${from} → ${to} in ${r.frames.length} frame(s)`);
  if (result.status === 200 && result.data.action) {
    state.nextTrackId = Math.max(state.nextTrackId, to + 1);
    select(to);
  }
}

function newTrackIdPreview() {
  return Math.max(state.nextTrackId, ...[...rowsHere().keys()].map((t) => t + 1), 0);
}

async function deleteTrack() {
  if (state.selected === null) return;
  const track = state.selected;
  const form = await ask(`Delete track ${track}?`, `<p>All its boxes, head angles and joints in every frame. Undo brings them back.</p>`);
  if (form) serverAction("DELETE", `/api/tracks/${track}`, undefined, (r) => `Deleted track ${track} (${r.changed} rows)`);
}

async function prefill() {
  const sources = state.rec.prefill_sources;
  if (!sources.length) {
    toast("Nothing to prefill from: the recording has no ground truth and no results file was given (--results)");
    return;
  }
  const names = { gt: "the recording's ground truth", results: "the pipeline's results (tracks, head, skeleton)" };
  const offset = state.tracks.length ? state.nextTrackId : 0;
  const form = await ask("Prefill", `
    ${sources.map((s, i) => `<label><input type="radio" name="source" value="${s}" ${i ? "" : "checked"}> ${names[s]}</label>`).join("")}
    <label>Add to their track ids <input name="offset" type="number" min="0" step="1" value="${offset}"></label>
    <p>Only frames and tracks without a box are filled. Undo removes everything it added.</p>`);
  if (!form) return;
  serverAction("POST", "/api/prefill", { source: form.get("source"), id_offset: Number(form.get("offset") || 0) },
    (r) => `Prefilled ${r.changed} rows (${r.skipped} already there)`);
}

function undo() {
  serverAction("POST", "/api/undo", undefined);
}

function redo() {
  serverAction("POST", "/api/redo", undefined);
}

// -- dialogs and panels --------------------------------------------------------------------------------------------
let dialogDone = null;
function ask(title, html) {
  $("dialog-title").textContent = title;
  $("dialog-body").innerHTML = html;
  $("dialog").classList.remove("hidden");
  const first = $("dialog-body").querySelector("input[type=number]") || $("dialog-ok");
  first.focus();
  if (first.select) first.select();
  return new Promise((resolve) => {
    dialogDone = (value) => {
      $("dialog").classList.add("hidden");
      if (document.activeElement) document.activeElement.blur(); // keys go to the tool again
      dialogDone = null;
      resolve(value);
    };
  });
}

function updateMode() {
  const skeleton = state.mode === "skeleton";
  $("mode-label").textContent = skeleton ? "skeleton" : "edit";
  $("mode-label").classList.toggle("skeleton", skeleton);
  const banner = $("banner");
  banner.classList.toggle("hidden", !skeleton);
  if (skeleton) {
    banner.innerHTML = `Track ${state.selected}: click the <b>${JOINT_LABELS[state.joint]}</b> (${state.joint + 1}/8) · `
      + "right click / O occluded · N unlabelled · Backspace back · Esc done";
  }
  updatePanel();
  draw();
}

function describeRow(row) {
  const labelled = row.joints ? row.joints.filter((j) => j[2] > 0).length : 0;
  const yaw = row.head_yaw_deg === null ? "no yaw" : `yaw ${Math.round(row.head_yaw_deg)}°`;
  return `${yaw} · ${labelled}/8 joints`;
}

function updatePanel() {
  const people = $("people");
  people.replaceChildren();
  for (const row of [...rowsHere().values()].sort((a, b) => a.track_id - b.track_id)) {
    const item = document.createElement("li");
    item.dataset.track = String(row.track_id);
    item.classList.toggle("selected", row.track_id === state.selected);
    item.innerHTML = `<span class="swatch" style="background:${trackColor(row.track_id)}"></span>`
      + `<span>track ${row.track_id}</span><span class="status">${describeRow(row)}</span>`;
    item.addEventListener("click", () => select(row.track_id));
    people.append(item);
  }
  const row = selectedRow();
  $("track-actions").classList.toggle("hidden", state.selected === null);
  if (state.selected === null) {
    $("track-title").textContent = "No one selected";
    $("track-details").innerHTML = "Drag on the image to draw a box. <kbd>Tab</kbd> selects the next person.";
    return;
  }
  $("track-title").innerHTML = `<span class="swatch" style="background:${trackColor(state.selected)}"></span> Track ${state.selected}`;
  if (!row) {
    $("track-details").innerHTML = "No box in this frame: drag on the image to draw one, or <kbd>C</kbd> to copy the previous frame's.";
    return;
  }
  const box = row.box.map((v) => v.toFixed(1)).join(", ");
  const joints = JOINT_LABELS.map((name, index) => {
    const joint = row.joints ? row.joints[index] : [0, 0, 0];
    const mark = ["–", "occluded", "visible"][joint[2]];
    const current = state.mode === "skeleton" && index === state.joint ? " current" : "";
    return `<tr class="joint${current}" data-joint="${index}"><td>${name}</td><td>${mark}</td></tr>`;
  }).join("");
  $("track-details").innerHTML = `<table>
    <tr><td>box</td><td>${box}</td></tr>
    <tr><td>head yaw</td><td id="yaw-value">${row.head_yaw_deg === null ? "–" : `${row.head_yaw_deg.toFixed(1)}°`}</td></tr>
    <tr><td>kind</td><td>${row.keyframe ? "keyframe" : "not a keyframe"} · ${row.source}${row.ignore ? " · ignored (not scored)" : ""}</td></tr>
    ${joints}</table>`;
  for (const element of $("track-details").querySelectorAll("tr.joint")) {
    element.addEventListener("click", () => startSkeleton(Number(element.dataset.joint)));
  }
}

function renderProgress() {
  const counts = state.tracks.reduce((sum, t) => ({
    rows: sum.rows + t.frames, heads: sum.heads + t.heads, skeletons: sum.skeletons + t.skeletons, complete: sum.complete + t.complete_skeletons,
  }), { rows: 0, heads: 0, skeletons: 0, complete: 0 });
  $("progress-summary").textContent = `${state.tracks.length} tracks · ${counts.rows} boxes · ${counts.heads} head angles · `
    + `${counts.skeletons} skeletons (${counts.complete} with all 8 joints) · ${state.rec.frames} frames`;
  const body = $("progress-table").querySelector("tbody");
  body.replaceChildren();
  const percent = (n, d) => (d ? `${Math.round((100 * n) / d)}%` : "–");
  for (const track of state.tracks) {
    const line = document.createElement("tr");
    line.dataset.track = String(track.track_id);
    const span = track.last_frame - track.first_frame + 1;
    line.innerHTML = `<td><span class="swatch" style="background:${trackColor(track.track_id)}"></span></td>
      <td>${track.track_id}</td><td>${track.frames}</td><td>${track.keyframes}</td><td>${percent(track.heads, track.frames)}</td>
      <td>${percent(track.skeletons, track.frames)}</td><td>${track.complete_skeletons}</td>
      <td>${track.first_frame}–${track.last_frame} (${percent(track.frames, span)} filled)</td><td><canvas></canvas></td>`;
    line.addEventListener("click", () => {
      $("progress").classList.add("hidden");
      select(track.track_id);
      goTo(track.first_frame);
    });
    body.append(line);
    const bar = line.querySelector("canvas");
    bar.width = 220;
    bar.height = 10;
    const g = bar.getContext("2d");
    const x0 = (track.first_frame / state.rec.frames) * 220;
    const x1 = ((track.last_frame + 1) / state.rec.frames) * 220;
    g.fillStyle = trackColor(track.track_id, 0.25 + 0.75 * (track.frames / span));
    g.fillRect(x0, 0, Math.max(1, x1 - x0), 10);
  }
}

function toggleOverlay(id) {
  const element = $(id);
  const opening = element.classList.contains("hidden");
  for (const other of ["help", "progress"]) $(other).classList.add("hidden");
  if (opening) {
    element.classList.remove("hidden");
    if (id === "progress") {
      renderProgress();
      refreshTracks();
    }
  }
}

// -- pointer -------------------------------------------------------------------------------------------------------
function jointAt(point) {
  const tolerance = 8 / state.view.scale;
  const rows = [...rowsHere().values()].sort((a, b) => (b.track_id === state.selected) - (a.track_id === state.selected));
  for (const row of rows) {
    if (!row.joints) continue;
    const index = row.joints.findIndex((j) => j[2] > 0 && distance(j, point) <= tolerance);
    if (index >= 0) return { row, index };
  }
  return null;
}

function hitTest(point) {
  const tolerance = 8 / state.view.scale;
  const joint = jointAt(point);
  if (joint) return { kind: "joint", ...joint };
  const row = selectedRow();
  if (row) {
    const { origin } = headAnchor(row);
    const onArrow = row.head_yaw_deg !== null && distance(arrowTip(row), point) <= tolerance * 1.3;
    if (onArrow || distance(origin, point) <= tolerance) return { kind: "yaw", row };
    const handle = handles(row.box).findIndex((h) => distance(h, point) <= tolerance);
    if (handle >= 0) return { kind: "resize", row, handle: HANDLE_NAMES[handle] };
  }
  const tip = [...rowsHere().values()].find((r) => r.head_yaw_deg !== null && distance(arrowTip(r), point) <= tolerance);
  if (tip) return { kind: "yaw", row: tip }; // any person's arrow turns, selected or not
  const under = [...rowsHere().values()].filter((r) => inside(r.box, point)).sort((a, b) => a.box[2] * a.box[3] - b.box[2] * b.box[3]);
  if (under.length) return { kind: "move", row: under[0] };
  return { kind: "draw" };
}

function onPointerDown(event) {
  if (!state.rec || !state.image) return;
  const point = toImage(event);
  state.pointer = point;
  if (event.button === 1 || (event.button === 0 && event.shiftKey)) {
    event.preventDefault();
    canvas.setPointerCapture(event.pointerId);
    state.drag = { kind: "pan", start: [event.clientX, event.clientY], view: { ...state.view } };
    return;
  }
  if (event.button !== 0) return;
  if (state.mode === "skeleton") {
    placeJoint(point, 2);
    return;
  }
  canvas.setPointerCapture(event.pointerId);
  const hit = hitTest(point);
  if (hit.row) select(hit.row.track_id);
  state.drag = { ...hit, start: point, box: hit.row ? [...hit.row.box] : null, changed: false };
  if (hit.kind === "draw") state.drag.created = null;
}

function onPointerMove(event) {
  if (!state.rec) return;
  const point = toImage(event);
  state.pointer = point;
  const drag = state.drag;
  if (!drag) {
    if (state.mode === "skeleton") scheduleDraw();
    return;
  }
  if (drag.kind === "pan") {
    state.view = { ...drag.view, x: drag.view.x + event.clientX - drag.start[0], y: drag.view.y + event.clientY - drag.start[1], fitted: false };
    scheduleDraw();
    return;
  }
  const { width, height } = state.rec;
  const moved = distance(point, drag.start) * state.view.scale > 3;
  if (drag.kind === "draw") {
    if (!moved && !drag.created) return;
    const [x1, y1] = [clamp(drag.start[0], 0, width), clamp(drag.start[1], 0, height)];
    const [x2, y2] = [clamp(point[0], 0, width), clamp(point[1], 0, height)];
    const box = [Math.min(x1, x2), Math.min(y1, y2), Math.max(1, Math.abs(x2 - x1)), Math.max(1, Math.abs(y2 - y1))];
    if (!drag.created) {
      const track = state.selected !== null && !rowsHere().has(state.selected) ? state.selected : newTrackId();
      drag.created = { frame: state.frame, track_id: track, box, head_yaw_deg: null, joints: null, ignore: false,
                       keyframe: true, source: "manual", version: null };
      rowsHere().set(track, drag.created);
      if (!state.frames.has(state.frame)) state.frames.set(state.frame, new Map([[track, drag.created]]));
      select(track);
    }
    drag.created.box = box;
    drag.changed = true;
  } else if (drag.kind === "move" && (moved || drag.changed)) {
    const [dx, dy] = [point[0] - drag.start[0], point[1] - drag.start[1]];
    const [x, y, w, h] = drag.box;
    drag.row.box = [clamp(x + dx, 1 - w, width - 1), clamp(y + dy, 1 - h, height - 1), w, h];
    drag.changed = true;
  } else if (drag.kind === "resize") {
    drag.row.box = resizeBox(drag.box, drag.handle, [clamp(point[0], 0, width), clamp(point[1], 0, height)]);
    drag.changed = true;
  } else if (drag.kind === "yaw" && moved) {
    drag.row.head_yaw_deg = yawFromPoint(headAnchor(drag.row).origin, point);
    drag.changed = true;
  } else if (drag.kind === "joint" && (moved || drag.changed)) {
    const joints = drag.row.joints.map((j) => [...j]);
    joints[drag.index] = [round2(clamp(point[0], 0, width)), round2(clamp(point[1], 0, height)), joints[drag.index][2]];
    drag.row.joints = joints;
    drag.changed = true;
  }
  scheduleDraw();
  if (drag.changed && drag.kind !== "draw") updatePanel();
}

function onPointerUp() {
  const drag = state.drag;
  state.drag = null;
  if (!drag || drag.kind === "pan") return;
  if (drag.kind === "draw" && !drag.created) {
    select(null);
    return;
  }
  const row = drag.created || drag.row;
  if (drag.changed && row) {
    row.keyframe = true;
    save(row);
  }
  draw();
  updatePanel();
}

function onContextMenu(event) {
  event.preventDefault();
  if (!state.rec) return;
  const point = toImage(event);
  if (state.mode === "skeleton") placeJoint(point, 1);
  else toggleOccluded(point);
}

function onWheel(event) {
  event.preventDefault();
  zoom(Math.exp(-event.deltaY * 0.0015), event.clientX, event.clientY);
}

// -- keyboard ------------------------------------------------------------------------------------------------------
function onKey(event) {
  if (!state.rec) return;
  if (!$("dialog").classList.contains("hidden")) {
    if (event.key === "Escape") dialogDone(null);
    return;
  }
  if (event.target instanceof HTMLInputElement && event.target.type !== "range") return;
  const k = event.key;
  const lower = k.length === 1 ? k.toLowerCase() : k;
  const overlayOpen = !$("help").classList.contains("hidden") || !$("progress").classList.contains("hidden");
  if (overlayOpen && k === "Escape") {
    $("help").classList.add("hidden");
    $("progress").classList.add("hidden");
    return;
  }
  if (event.ctrlKey || event.metaKey) {
    if (lower === "z" && !event.shiftKey) undo();
    else if ((lower === "z" && event.shiftKey) || lower === "y") redo();
    else return;
    event.preventDefault();
    return;
  }
  const handled = handleKey(k, lower, event.shiftKey);
  if (handled) event.preventDefault();
}

function handleKey(k, lower, shift) {
  if (state.mode === "skeleton") {
    if (k === "Escape") {
      stopSkeleton();
      return true;
    }
    if (lower === "o" || lower === "n") {
      placeJoint(lower === "o" ? state.pointer || [-1, -1] : [0, 0], lower === "o" ? 1 : 0);
      return true;
    }
    if (k === "Backspace") {
      state.joint = Math.max(0, state.joint - 1);
      updateMode();
      return true;
    }
    // Joints belong to one frame: moving to another ends skeleton mode; yaw keys and help still work.
    if (k.startsWith("Arrow") || k === "Home" || k === "End" || k === " ") stopSkeleton();
    else if (!(k in YAW_KEYS || k === "5" || k === "?")) return false;
  }
  const step = shift ? 10 : 1;
  if (k === "ArrowRight") goTo(state.frame + step);
  else if (k === "ArrowLeft") goTo(state.frame - step);
  else if (k === "Home") goTo(0);
  else if (k === "End") goTo(state.rec.frames - 1);
  else if (k === " ") togglePlay();
  else if (k === "?" || lower === "h") toggleOverlay("help");
  else if (lower === "p") toggleOverlay("progress");
  else if (lower === "f") fit();
  else if (k === "+" || k === "=") zoom(1.25);
  else if (k === "-") zoom(0.8);
  else if (k === "Tab") cycleSelection(shift ? -1 : 1);
  else if (k === "Escape") select(null);
  else if (k in YAW_KEYS) setYaw(YAW_KEYS[k]);
  else if (k === "5") setYaw(null);
  else if (lower === "k") startSkeleton();
  else if (lower === "o") toggleOccluded(state.pointer || [-1e9, -1e9]);
  else if (lower === "i") changeId();
  else if (lower === "s") split();
  else if (lower === "m") mergeInto();
  else if (lower === "c") copyPrevious();
  else if (lower === "e") toggleKeyframe();
  else if (lower === "x") toggleIgnore();
  else if (lower === "l") interpolateSelected("linear");
  else if (lower === "g") interpolateSelected("gh");
  else if ((k === "Delete" || k === "Backspace") && shift) deleteTrack();
  else if (k === "Delete" || k === "Backspace") {
    const row = selectedRow();
    if (row) remove(row);
  } else return false;
  return true;
}

// -- start ---------------------------------------------------------------------------------------------------------
function wire() {
  canvas.addEventListener("pointerdown", onPointerDown);
  canvas.addEventListener("pointermove", onPointerMove);
  canvas.addEventListener("pointerup", onPointerUp);
  canvas.addEventListener("pointercancel", onPointerUp);
  canvas.addEventListener("contextmenu", onContextMenu);
  canvas.addEventListener("wheel", onWheel, { passive: false });
  canvas.addEventListener("pointerleave", () => {
    if (state.mode === "skeleton") scheduleDraw();
  });
  window.addEventListener("keydown", onKey);
  $("slider").addEventListener("input", (event) => goTo(Number(event.target.value)));
  $("play-button").addEventListener("click", togglePlay);
  $("help-button").addEventListener("click", () => toggleOverlay("help"));
  $("progress-button").addEventListener("click", () => toggleOverlay("progress"));
  $("prefill-button").addEventListener("click", prefill);
  for (const overlay of ["help", "progress"]) {
    $(overlay).addEventListener("click", (event) => {
      if (event.target === $(overlay)) $(overlay).classList.add("hidden");
    });
  }
  $("dialog-form").addEventListener("submit", (event) => {
    event.preventDefault();
    if (dialogDone) dialogDone(new FormData($("dialog-form")));
  });
  $("dialog-cancel").addEventListener("click", () => dialogDone && dialogDone(null));
  timeline.addEventListener("click", (event) => {
    const rect = timeline.getBoundingClientRect();
    goTo(Math.floor(((event.clientX - rect.left) / rect.width) * state.rec.frames));
  });
  const actions = {
    "change-id": changeId, split, merge: mergeInto, skeleton: () => startSkeleton(), keyframe: toggleKeyframe,
    "copy-previous": copyPrevious, "delete-box": () => selectedRow() && remove(selectedRow()), "delete-track": deleteTrack,
  };
  for (const button of document.querySelectorAll("#track-actions button[data-action]")) {
    button.addEventListener("click", () => actions[button.dataset.action]());
  }
  new ResizeObserver(() => {
    if (state.rec && state.view.fitted) fit();
    else draw();
    drawTimeline();
  }).observe($("viewer"));
  api.onPendingChange = (pending) => {
    $("save-state").textContent = pending ? `saving ${pending}…` : "saved";
    $("save-state").classList.toggle("saving", pending > 0);
  };
  window.addEventListener("beforeunload", (event) => {
    if (api.pending) event.preventDefault();
  });
}

async function start() {
  wire();
  const result = await api.get("/api/recording");
  if (result.status !== 200) {
    toast(`Cannot load the recording: ${describeError(result)}`, "error");
    return;
  }
  state.rec = result.data;
  state.nextTrackId = result.data.annotated.next_track_id;
  document.title = `${state.rec.name} · DetTA annotator`;
  $("title").textContent = state.rec.name;
  $("slider").max = String(state.rec.frames - 1);
  $("prefill-button").classList.toggle("hidden", !state.rec.prefill_sources.length);
  const names = { linear: "Interpolate linear (L)", gh: "Interpolate g-h (G)" };
  for (const method of state.rec.interpolation_methods) {
    const button = document.createElement("button");
    button.textContent = names[method] || `Interpolate ${method}`;
    button.title = "fill the frames between this track's keyframes";
    button.addEventListener("click", () => interpolateSelected(method));
    $("interpolate-buttons").append(button);
  }
  fit();
  refreshTracks();
  const match = /frame=(\d+)/.exec(location.hash);
  await goTo(match ? Number(match[1]) : 0);
  fit();
}

window.annotator = { state, goTo, imageToClient, idle: () => api.idle(), frameTimes: state.frameTimes };
start();

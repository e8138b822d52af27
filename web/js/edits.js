// Edits: every change is sent at once (PUT with the version last seen, queued behind earlier writes); a 409 means
// another tab or tool changed that person first, and the person is reloaded. Server-side actions (relabel,
// interpolate, prefill, undo…) go through ``serverAction``. Each edit asks for ``render()``.

import { describeError } from "./api.js";
import { ensureFrame, invalidate, refreshFrame, refreshTrackRows, refreshTracks } from "./cache.js";
import { jointAt } from "./input.js";
import { ask, toast, updateMode } from "./panel.js";
import { api, key, round2, rowsHere, rowsLeftToRight, selectedRow, state } from "./state.js";
import { insideImage, render } from "./view.js";

// -- writing ---------------------------------------------------------------------------------------------------------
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

// Sends a row (created or changed here) and asks for a render; a save already queued for it will send the latest
// content anyway.
export function save(row) {
  render();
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

export function remove(row) {
  const id = key(row.frame, row.track_id);
  const rows = state.frames.get(row.frame);
  if (rows) rows.delete(row.track_id);
  render();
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
  if (row.frame === state.frame) render();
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

// -- selection -------------------------------------------------------------------------------------------------------
// The id a new track gets: above every id in use (on the server and in this frame); taken by the call.
export function newTrackId() {
  const id = freeTrackId();
  state.nextTrackId = id + 1;
  return id;
}

function freeTrackId() {
  return Math.max(state.nextTrackId, ...[...rowsHere().keys()].map((t) => t + 1), 0);
}

export function select(trackId) {
  if (state.selected !== trackId) {
    state.selected = trackId;
    refreshTrackRows();
  }
  render();
}

export function cycleSelection(step) {
  const rows = rowsLeftToRight();
  if (!rows.length) return;
  const index = rows.findIndex((r) => r.track_id === state.selected);
  select(rows[(index + step + rows.length) % rows.length].track_id);
}

// -- one person ------------------------------------------------------------------------------------------------------
export function setYaw(yaw) {
  const row = selectedRow();
  if (!row) {
    toast("Select a person first (click a box or press Tab)");
    return;
  }
  row.head_yaw_deg = yaw;
  row.keyframe = true;
  save(row);
}

function firstUnlabelled(row) {
  if (!row.joints) return 0;
  const index = row.joints.findIndex((j) => j[2] === 0);
  return index < 0 ? 0 : index;
}

function complete(row) {
  return row.joints && row.joints.every((j) => j[2] > 0);
}

export function startSkeleton(jointIndex) {
  let row = selectedRow();
  if (!row) row = rowsLeftToRight().find((r) => !complete(r));
  if (!row) {
    toast("Draw a box first: joints belong to a person's box");
    return;
  }
  select(row.track_id);
  state.mode = "skeleton";
  state.joint = jointIndex ?? firstUnlabelled(row);
  updateMode();
}

export function stopSkeleton() {
  state.mode = "edit";
  updateMode();
}

// Skeleton mode: the current joint at ``point`` with ``visibility`` (0 = unlabelled, 1 occluded, 2 visible).
export function placeJoint(point, visibility) {
  const row = selectedRow();
  if (!row) {
    stopSkeleton();
    return;
  }
  if (visibility > 0 && !insideImage(point)) {
    toast("That is outside the image: press N to leave the joint unlabelled");
    return;
  }
  const joints = row.joints ? row.joints.map((j) => [...j]) : state.jointLabels.map(() => [0, 0, 0]);
  joints[state.joint] = visibility === 0 ? [0, 0, 0] : [round2(point[0]), round2(point[1]), visibility];
  row.joints = joints.every((j) => j[2] === 0) ? null : joints;
  row.keyframe = true;
  save(row);
  state.joint += 1;
  if (state.joint >= state.jointLabels.length) advanceSkeleton(row);
  updateMode();
}

// After a person's last joint: on to the next person of the frame (left to right) who has not got them all.
function advanceSkeleton(done) {
  const rows = rowsLeftToRight();
  const start = rows.findIndex((r) => r.track_id === done.track_id);
  const next = [...rows.slice(start + 1), ...rows.slice(0, start)].find((r) => !complete(r));
  if (next) {
    select(next.track_id);
    state.joint = firstUnlabelled(next);
    toast(`Track ${done.track_id} done; now track ${next.track_id}`);
  } else {
    stopSkeleton();
    toast(`Every person in this frame has all ${state.jointLabels.length} joints`);
  }
}

export function toggleOccluded(point) {
  const hit = jointAt(point);
  if (!hit) return false;
  const joints = hit.row.joints.map((j) => [...j]);
  joints[hit.index][2] = joints[hit.index][2] === 2 ? 1 : 2;
  hit.row.joints = joints;
  hit.row.keyframe = true;
  save(hit.row);
  return true;
}

export async function copyPrevious() {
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
}

export function toggleIgnore() {
  const row = selectedRow();
  if (!row) return;
  row.ignore = !row.ignore;
  row.keyframe = true;
  save(row);
}

export function toggleKeyframe() {
  const row = selectedRow();
  if (!row) return;
  row.keyframe = !row.keyframe;
  save(row);
}

export function deleteSelectedBox() {
  const row = selectedRow();
  if (row) remove(row);
}

// -- tracks ----------------------------------------------------------------------------------------------------------
export function interpolateSelected(method) {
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

export async function changeId() {
  if (state.selected === null) return;
  const form = await ask(`Change the id of track ${state.selected}`, `
    <label>New id <input name="id" type="number" min="0" step="1" value="${freeTrackId()}" required></label>
    <label><input type="radio" name="scope" value="frame" checked> this frame only</label>
    <label><input type="radio" name="scope" value="after"> from this frame on (split)</label>
    <label><input type="radio" name="scope" value="all"> the whole track (merge, if the id is taken elsewhere)</label>`);
  if (!form) return;
  const target = Number(form.get("id"));
  const scope = form.get("scope");
  const range = scope === "frame" ? { first: state.frame, last: state.frame } : scope === "after" ? { first: state.frame } : {};
  relabel(state.selected, target, range);
}

export async function mergeInto() {
  if (state.selected === null) return;
  const other = [...rowsHere().keys()].find((t) => t !== state.selected);
  const form = await ask(`Merge track ${state.selected} into…`, `
    <label>Track id <input name="id" type="number" min="0" step="1" value="${other ?? ""}" required></label>
    <p>All boxes of track ${state.selected} move to that track (refused where both have a box in one frame).</p>`);
  if (form) relabel(state.selected, Number(form.get("id")), {});
}

export function split() {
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

export async function deleteTrack() {
  if (state.selected === null) return;
  const track = state.selected;
  const form = await ask(`Delete track ${track}?`, `<p>All its boxes, head angles and joints in every frame. Undo brings them back.</p>`);
  if (form) serverAction("DELETE", `/api/tracks/${track}`, undefined, (r) => `Deleted track ${track} (${r.changed} rows)`);
}

// -- the whole recording -----------------------------------------------------------------------------------------------
export async function prefill() {
  const sources = state.rec.prefill_sources;
  if (!sources.length) {
    toast("Nothing to prefill from: the recording has no ground truth and no results file was given (--results)");
    return;
  }
  const names = { gt: "the recording's ground truth", results: "the pipeline's results (tracks, head, skeleton)" };
  const tracks = await api.get("/api/tracks"); // the ids in use now, whoever drew them
  if (tracks.status === 200) state.nextTrackId = Math.max(state.nextTrackId, tracks.data.next_track_id);
  const offset = state.nextTrackId; // above every id in use: prefilled tracks never land on drawn ones
  const form = await ask("Prefill", `
    ${sources.map((s, i) => `<label><input type="radio" name="source" value="${s}" ${i ? "" : "checked"}> ${names[s]}</label>`).join("")}
    <label>Add to their track ids <input name="offset" type="number" min="0" step="1" value="${offset}"></label>
    <p>Only frames and tracks without a box are filled. Undo removes everything it added.</p>`);
  if (!form) return;
  serverAction("POST", "/api/prefill", { source: form.get("source"), id_offset: Number(form.get("offset") || 0) },
    (r) => `Prefilled ${r.changed} rows (${r.skipped} already there)`);
}

export function undo() {
  serverAction("POST", "/api/undo", undefined);
}

export function redo() {
  serverAction("POST", "/api/redo", undefined);
}

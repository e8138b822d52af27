// The frame cache: decoded images around the current frame, rows by frame (fetched in blocks), the track list and
// the selected track's rows. Everything here is a copy of the server's; writes go through edits.js.

import { describeError } from "./api.js";
import { renderProgress } from "./panel.js";
import { $, api, key, state } from "./state.js";
import { drawTimeline, render } from "./view.js";

const BLOCK = 100; // frames of annotations fetched per request
const IMAGE_CACHE = 64; // decoded frames kept

export function loadImage(frame) {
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

// Fetches the rows of block ``block`` (frames block*BLOCK ..) unless it is loaded or loading.
export function loadBlock(block) {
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

// The block holding ``frame``.
export function blockOf(frame) {
  return Math.floor(frame / BLOCK);
}

export async function refreshFrame(frame) {
  const result = await api.get(`/api/frames/${frame}/annotations`);
  if (result.status !== 200) return;
  storeRows(frame, result.data.annotations);
  if (frame === state.frame) render();
}

export async function ensureFrame(frame) {
  if (state.frames.has(frame)) return;
  const block = blockOf(frame);
  if (!state.blocks.has(block)) await loadBlock(block);
  else await state.blocks.get(block);
  if (!state.frames.has(frame)) await refreshFrame(frame);
}

// Forgets what the cache holds for ``frames`` (after a server-side action) and reloads the current frame.
export function invalidate(frames) {
  for (const frame of frames) {
    if (frame !== state.frame) state.frames.delete(frame);
  }
  refreshFrame(state.frame);
  refreshTracks();
}

let tracksTimer = null;
// Reloads the track list and the selected track's rows, at most once per 150 ms.
export function refreshTracks() {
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

export async function refreshTrackRows() {
  if (state.selected === null) {
    state.trackRows = [];
  } else {
    const result = await api.get(`/api/tracks/${state.selected}/annotations`);
    state.trackRows = result.status === 200 ? result.data.annotations : [];
  }
  drawTimeline();
}
